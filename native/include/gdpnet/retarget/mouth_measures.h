// Scale-free mouth measures for retargeting: a few numbers per frame that say how far a
// displacement field opens, widens, protrudes, drops or twists a mouth, taken the same
// way on any head (the model's own head and the character's), so that a character's
// shape keys can be matched to the model's predicted motion (retarget/solver.h).
//
// Canonical head frame (the caller rotates meshes into it): y up, the face looks towards
// +z, x points to the character's left. Any unit: every distance is a fraction of the
// rest mouth width W (corner to corner), so a uniformly scaled head gives the same
// measures.
//
// Landmarks come from a rest mesh and a set of lip vertices in any order: either the
// mouth's open boundary loop (rig::find_mouth_loop) or a band painted over both lips of a
// closed mouth. Corners are the lip vertices with extreme x; the lip line runs through
// the two corner points; lip vertices in the central band above that line form the upper
// lip, those below it the lower lip; the chin is the front of the face below the mouth.
//
// Every measure is a fixed weighted sum of displacement components (weights from the rest
// mesh only), so measure(sum_k w_k D_k) = sum_k w_k measure(D_k): the solver relies on it.
#pragma once

#include "gdpnet/common.h"

#include <Eigen/Core>

#include <cstdint>
#include <vector>

namespace gdpnet::retarget {

/// The measures, in this order (each divided by W; d is the displacement):
///   lip_gap           mean d_y(upper) - mean d_y(lower)       (> 0: the lips part)
///   mouth_width       mean d_x(left corner) - mean d_x(right)  (> 0: wider)
///   protrusion        (mean d_z(upper) + mean d_z(lower)) / 2  (> 0: lips forward)
///   jaw_drop          -mean d_y(chin)                          (> 0: chin down)
///   upper_lip_raise   mean d_y(upper)                          (> 0: upper lip up)
///   lower_lip_drop    -mean d_y(lower)                         (> 0: lower lip down)
///   corner_height     (mean d_y(left) + mean d_y(right)) / 2   (> 0: corners up, a smile)
///   corner_asymmetry  mean d_y(left) - mean d_y(right)         (> 0: left corner higher)
///   mouth_shift       (mean d_x(left) + mean d_x(right)) / 2   (> 0: mouth to the left)
enum Measure {
  kLipGap,
  kMouthWidth,
  kProtrusion,
  kJawDrop,
  kUpperLipRaise,
  kLowerLipDrop,
  kCornerHeight,
  kCornerAsymmetry,
  kMouthShift,
  kMeasures
};

/// "lip_gap", "mouth_width", ...; InvalidArgument for m outside [0, kMeasures).
const char* measure_name(int m);

/// Where the landmarks are looked for; every value is a fraction of the mouth width W.
struct LandmarkConfig {
  /// Corners: lip vertices within this of the extreme x on each side, weighted by how
  /// close they are to it (1 at the extreme, 0 at the band's edge).
  double corner_band = 0.10;
  /// Upper and lower lip: lip vertices with |x - centre x| below this, weighted by
  /// 1 - (dx / band)^2 so that the middle of the mouth counts most.
  double centre_band = 0.25;
  /// Lip vertices closer than this to the lip line count partly (weight rising smoothly
  /// from 0 on the line): on a closed mouth the seam belongs to neither lip.
  double line_tolerance = 0.01;
  /// Lip vertices are weighted by exp(-(distance to the lip line / this)^2): on a painted
  /// band the lip edges count more than the skin far above or below them.
  double lip_falloff = 0.2;
  /// Chin: non-lip vertices between these distances below the mouth centre, weighted
  /// from 0 at chin_top up to 1 at chin_top + chin_ramp (the skin just below the lower lip
  /// follows the lip more than the jaw) ...
  double chin_top = 0.3, chin_bottom = 1.2, chin_ramp = 0.3;
  /// ... within this of the centre in x (weighted by 1 - (dx / this)^2) ...
  double chin_half_width = 0.5;
  /// ... no further than this behind the centre ...
  double chin_max_depth = 1.0;
  /// ... and on the front surface: within chin_front_depth of the front-most vertex
  /// around it (cells of chin_front_radius in x and y: its own and the eight next to it),
  /// so that teeth, tongue and the inside of the mouth are left out.
  double chin_front_radius = 0.1, chin_front_depth = 0.1;

  /// InvalidArgument naming the first value out of range.
  void validate() const;
};

/// Mouth landmarks of one rest mesh. Each vertex set has its weights (same length,
/// summing to 1), fixed by the rest shape.
struct MouthLandmarks {
  /// Mouth centre: x and y half way between the two corner points, z the mean z of the
  /// upper and lower lip vertices.
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double width = 0;                               ///< rest corner-to-corner width W
  std::vector<int32_t> upper, lower;              ///< central upper-lip / lower-lip vertices
  std::vector<int32_t> left_corner, right_corner; ///< corner vertices (+x is the left)
  std::vector<int32_t> chin;                      ///< lower-face vertices for the jaw drop
  std::vector<double> upper_weights, lower_weights, left_weights, right_weights, chin_weights;
};

/// Landmarks of a rest mesh (N x 3) from its lip vertices (any order, duplicates
/// ignored). Throws InvalidArgument for fewer than 6 lip vertices, indices out of range,
/// non-finite vertices, lips with no width, no lip vertex on one side of the lip line,
/// or no chin vertex.
MouthLandmarks mouth_landmarks(const MatR<float>& rest, const std::vector<int32_t>& lips,
                               const LandmarkConfig& cfg = {});

/// The measures of displacement fields: displacement (frames, num_vertices, 3)
/// row-major -> (frames, kMeasures), each divided by the rest width. Throws
/// InvalidArgument when a landmark index is not below num_vertices or a displacement the
/// measures read is not finite.
MatR<float> measure(const MouthLandmarks& lm, const float* displacement, int64_t frames, int64_t num_vertices);

}  // namespace gdpnet::retarget
