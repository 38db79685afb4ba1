// A procedural mouth rig built from a mesh's mouth boundary loop, so that it works on
// the FLAME template and on any head with an open mouth (the demo head). It turns one
// articulation vector (articulation.h) into per-vertex displacements:
//   jaw      rotation of the lower face about a transverse axis behind the mouth
//   round    lips drawn towards the mouth centre (narrower aperture)
//   protrude lips pushed forward (+z)
//   spread   lips pulled sideways (wider mouth)
//   close    upper and lower lips pressed together, holding back the jaw's opening
//   tuck     lower lip raised and drawn back under the upper teeth
// Conventions (FLAME): metres, y up, the face looks towards +z.
#pragma once

#include "gdpnet/synth/articulation.h"
#include "gdpnet/common.h"

#include <vector>

namespace gdpnet::rig {

struct RigConfig {
  /// Lip gap added at jaw = 1, measured by lip_gap() (10-15 mm on a FLAME head). The rig
  /// calibrates the jaw angle on the template so that this holds.
  double jaw_max_opening_m = 0.015;
  double protrusion_m = 0.007;
  double round_fraction = 0.35;      ///< share of the mouth half-width removed at round = 1
  double spread_fraction = 0.18;     ///< share added at spread = 1
  double tuck_up_m = 0.004, tuck_back_m = 0.004;
  double lip_falloff = 1.1;          ///< lip influence radius, in mouth half-widths
  double jaw_falloff = 1.6;          ///< lower-face influence radius, in mouth widths
};

/// Boundary loops of a triangle mesh: edges used by exactly one face, grouped into
/// connected chains, each in walking order. F  #F by 3. Loops are sorted by size
/// (largest first). A boundary vertex shared by two loops ends up in the first one walked.
std::vector<std::vector<int32_t>> boundary_loops(const MatR<int32_t>& F);

/// The mouth's boundary loop of a head (y up, face towards +z): among the boundary loops
/// with 6+ vertices, those wider (x) than 1.5x their height (y), narrower than 45% of the
/// head's largest extent and in front of the mean z; the most frontal one wins. Works on
/// FLAME (32 vertices) and the demo head (22). Throws InvalidArgument naming how many
/// loops were seen when none qualifies (a closed mouth, or a mesh that is not a head).
std::vector<int32_t> find_mouth_loop(const MatR<float>& V, const MatR<int32_t>& F);

/// Rig data derived from a template and its mouth loop.
class MouthRig {
 public:
  /// V  #V by 3 template vertices; loop  indices of the mouth boundary loop (any order).
  /// Throws InvalidArgument for fewer than 6 loop vertices or indices out of range.
  MouthRig(const MatR<float>& V, const std::vector<int32_t>& loop, const RigConfig& cfg = {});

  /// Displacements #V by 3 for one articulation vector.
  MatR<float> displacement(const articulation::Target& a) const;

  /// Vertices of every frame: out (F, #V, 3) = template + displacement(track row f).
  void animate(const MatR<float>& track, float* out) const;

  /// Lip gap: mean vertical distance between the upper- and lower-lip loop vertices
  /// near the mouth centre, for vertices `verts` (#V by 3).
  double lip_gap(const float* verts) const;

  const std::vector<int32_t>& upper_lip() const { return upper_; }
  const std::vector<int32_t>& lower_lip() const { return lower_; }
  /// Vertices the rig moves noticeably (lip weight > 0.5): the "lip region" for LVE.
  std::vector<int32_t> lip_region() const;

 private:
  MatR<float> V_;
  RigConfig cfg_;
  Eigen::Vector3d centre_;
  double half_width_ = 0;
  double jaw_gain_ = 1;   // jaw angle per unit of the jaw channel, calibrated (radians)
  double close_each_m_ = 0.0015;  // how far closure moves each lip: half the rest gap
  std::vector<int32_t> upper_, lower_;
  std::vector<float> w_lip_, w_jaw_, side_;  // per vertex: lip weight, lower-face weight, +1 upper / -1 lower
};

}  // namespace gdpnet::rig
