// A human head generated in code, for demos and tests that need a face mesh without
// the FLAME model files (which cannot be redistributed).
//
// The head follows FLAME's conventions: metres, y up, the face looking towards +z,
// about 0.16 m wide and 0.23 m from crown to chin, centred roughly at the origin, with
// a neck stump that ends in an open boundary loop at y = -0.18 and an OPEN MOUTH: the
// lips meet along a thin slit that is a boundary loop of the mesh (a hole between
// the upper and the lower lip, like FLAME's 32-vertex mouth loop), so that a mouth rig
// can open the jaw and round the lips.
//
// Construction (see demo_head.cpp): a (row, column) grid around the vertical axis with
// one pole vertex at the crown. Each column is a smooth profile curve (a Catmull-Rom
// spline through 12 anatomical control points: crown, forehead, brow, eyes, nose,
// mouth, chin, jaw, throat, neck), interpolated between five hand-made profiles at
// 0, 45, 90, 135 and 180 degrees from the front. Face features (brow ridge, eye
// sockets and eyeballs, nose and alae, cheekbones, cheeks, lips, chin, ears) are
// smooth bumps displaced along the normals of that base surface. The mouth slit is
// the band of quads between two grid rows that are pulled together across the mouth
// and then left out. Deterministic: no randomness at all.
#pragma once

#include "gdpnet/common.h"
#include "gdpnet/io/mesh.h"

#include <cstdint>
#include <vector>

namespace gdpnet::mesh {

/// Parameters of make_demo_head. The defaults give 4,961 vertices, 9,820 faces and a 22-vertex mouth loop.
struct DemoHeadConfig {
  /// Vertices around the vertical axis in every row (even, >= 24); denser at the face.
  int columns = 80;
  /// Rows below the crown pole, down to the neck boundary (>= 24); denser at the face.
  /// #V = 1 + rows * columns.
  int rows = 62;
  /// Height of the mouth slit (metres, before `scale`); FLAME's mouth is at -0.048.
  float mouth_y = -0.050f;
  /// Half the mouth width (corner to centre, metres, in 0.010 .. 0.035).
  float mouth_half_width = 0.024f;
  /// Gap between the lips at the centre of the slit and at its corners (metres, > 0).
  float mouth_gap = 0.0016f;
  float mouth_corner_gap = 0.0005f;
  /// How far the nose tip stands out of the face (metres, >= 0).
  float nose_length = 0.022f;
  /// Add ear bulges on the sides of the head.
  bool ears = true;
  /// Uniform scale applied to the finished head (> 0).
  float scale = 1.0f;
};

/// The generated head and the vertex sets a mouth rig needs.
struct DemoHead {
  Mesh mesh;  ///< V #V by 3 (pole first, then row by row), F #F by 3, outward-facing
  /// The mouth's boundary loop, in order around the loop (consecutive entries, and the
  /// last and the first, are joined by boundary edges): the upper lip's edge from the
  /// right corner (-x) to the left corner (+x), then the lower lip's edge back.
  std::vector<int32_t> mouth_loop;
  /// The vertices of the lips (the rows around the slit across the mouth, mouth_loop
  /// included), sorted ascending.
  std::vector<int32_t> lip_vertices;
  /// The neck's boundary loop (the last row), in column order.
  std::vector<int32_t> neck_loop;
};

/// Builds the demo head. Throws InvalidArgument for a configuration out of range.
DemoHead make_demo_head(const DemoHeadConfig& config = {});

}  // namespace gdpnet::mesh
