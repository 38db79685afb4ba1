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
// The face: almond-shaped eye openings (28 mm wide) with the eyeball and a bulging
// cornea in them, upper and lower lids standing in front of the eyeball with a crease
// above the upper lid, in sockets under a brow ridge; arched brows; a nose with a
// narrow bridge, a rounded tip, nostril wings (alae) set off by a groove, and nostrils
// under the tip; a philtrum down to a cupid's bow; a full upper and a fuller lower lip,
// each a roll of red standing about 4 mm out of the skin, bordered by a crease, with
// dimpled corners; nasolabial folds, cheekbones, cheeks, the groove above the chin
// and the chin. Every vertex is labelled with what it shows (Region: skin, lips,
// brows, eye white, iris, pupil) so that a renderer can colour it; the pupil is the
// grid vertex nearest the eye's centre, so each eye has a white, an iris and a pupil,
// looking forward, at any grid resolution.
//
// Construction (see demo_head.cpp): a (row, column) grid around the vertical axis with
// one pole vertex at the crown. Each column is a smooth profile curve (a Catmull-Rom
// spline through 12 anatomical control points: crown, forehead, brow, eyes, nose,
// mouth, chin, jaw, throat, neck), interpolated between five hand-made profiles at
// 0, 45, 90, 135 and 180 degrees from the front. Rows are densest at the eyes (2.6 mm
// apart), the brows, the nose and the mouth (3 to 4 mm), columns at the eyes and the
// mouth's corners (3.2 mm). Face features are smooth bumps displaced along the normals
// of that base surface. Each quad is split along the diagonal that follows the
// featured surface (mirror-symmetric), so that lids, lip borders and the nose do not
// zigzag. The mouth slit is the band of quads between two grid rows that are pulled
// together across the mouth and then left out. Deterministic: no randomness at all.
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

/// What a vertex of the demo head shows (DemoHead::regions), for colouring it.
enum Region : uint8_t {
  kSkin = 0,      ///< everything not named below
  kLips = 1,      ///< the red of the lips (vermilion) between their borders; the mouth loop
  kBrows = 2,     ///< the eyebrows, an arched band above each eye
  kEyeWhite = 3,  ///< the white of the eye (sclera) seen between the lids
  kIris = 4,      ///< the iris: within 6 mm of the eye's centre, between the lids
  kPupil = 5,     ///< the pupil: the vertex at the eye's centre (and any within 2 mm)
};
/// Number of Region values.
constexpr int kNumRegions = 6;

/// The name of a Region: "skin", "lips", "brows", "eye_white", "iris", "pupil".
/// Throws InvalidArgument for a value outside 0 .. kNumRegions - 1.
const char* region_name(int region);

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
  /// What each vertex shows, a Region value (#V), left-right symmetric like the mesh.
  std::vector<uint8_t> regions;
};

/// Builds the demo head. Throws InvalidArgument for a configuration out of range.
DemoHead make_demo_head(const DemoHeadConfig& config = {});

}  // namespace gdpnet::mesh
