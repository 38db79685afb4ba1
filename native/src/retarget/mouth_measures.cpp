// Mouth landmarks and measures; see gdpnet/retarget/mouth_measures.h for the contract.
#include "gdpnet/retarget/mouth_measures.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <numeric>
#include <string>
#include <utility>

namespace gdpnet::retarget {

namespace {

constexpr std::array<const char*, kMeasures> kNames = {
    "lip_gap",       "mouth_width",    "protrusion",    "jaw_drop",   "upper_lip_raise",
    "lower_lip_drop", "corner_height", "corner_asymmetry", "mouth_shift"};

Eigen::Vector3d vertex(const MatR<float>& V, int32_t i) { return V.row(i).cast<double>().transpose(); }

/// Weighted median of `values`, interpolated between the mass centres of the sorted
/// samples, so that two equal samples give their mean.
double weighted_median(std::vector<std::pair<double, double>> value_weight) {
  std::sort(value_weight.begin(), value_weight.end());
  double total = 0;
  for (const auto& [v, w] : value_weight) total += w;
  double before = 0, prev_centre = 0, prev_value = value_weight.front().first;
  for (size_t i = 0; i < value_weight.size(); ++i) {
    const auto& [v, w] = value_weight[i];
    const double centre = (before + 0.5 * w) / total;
    if (centre >= 0.5) {
      if (i == 0 || centre == prev_centre) return v;
      return prev_value + (v - prev_value) * (0.5 - prev_centre) / (centre - prev_centre);
    }
    before += w;
    prev_centre = centre;
    prev_value = v;
  }
  return value_weight.back().first;
}

/// Scales weights to sum 1 and drops the vertices whose weight is 0.
void normalise(std::vector<int32_t>& idx, std::vector<double>& w) {
  std::vector<int32_t> keep_i;
  std::vector<double> keep_w;
  double sum = 0;
  for (size_t j = 0; j < idx.size(); ++j)
    if (w[j] > 0) {
      keep_i.push_back(idx[j]);
      keep_w.push_back(w[j]);
      sum += w[j];
    }
  for (double& x : keep_w) x /= sum;
  idx = std::move(keep_i);
  w = std::move(keep_w);
}

double smoothstep01(double s) {
  s = std::clamp(s, 0.0, 1.0);
  return s * s * (3 - 2 * s);
}

/// A corner: the lip vertices within `band` of the extreme x on one side (sign +1: the
/// largest x, the character's left), weighted 1 at the extreme down to 0 at the band's edge.
void find_corner(const MatR<float>& V, const std::vector<int32_t>& lips, double extreme, double band, int sign,
                 std::vector<int32_t>& idx, std::vector<double>& w) {
  for (int32_t i : lips) {
    const double inside = 1 - sign * (extreme - double(V(i, 0))) / band;  // 1 at the extreme
    if (inside > 0) {
      idx.push_back(i);
      w.push_back(inside);
    }
  }
  normalise(idx, w);
}

/// The corner's point: weighted mean x and z, weighted median y (robust to a painted band
/// that reaches further up than down, or the reverse).
Eigen::Vector3d corner_point(const MatR<float>& V, const std::vector<int32_t>& idx, const std::vector<double>& w) {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  std::vector<std::pair<double, double>> yw;
  for (size_t j = 0; j < idx.size(); ++j) {
    p += w[j] * vertex(V, idx[j]);
    yw.emplace_back(double(V(idx[j], 1)), w[j]);
  }
  p.y() = weighted_median(yw);
  return p;
}

/// The chin: the front surface of the lower face below the mouth (see LandmarkConfig).
void find_chin(const MatR<float>& V, const std::vector<char>& is_lip, const Eigen::Vector3d& c, double W,
               const LandmarkConfig& cfg, std::vector<int32_t>& idx, std::vector<double>& w) {
  const double r = cfg.chin_front_radius * W;
  const double top = c.y() - cfg.chin_top * W, bottom = c.y() - cfg.chin_bottom * W;
  const double half = cfg.chin_half_width * W, back = c.z() - cfg.chin_max_depth * W;
  // The front envelope over the region and a margin around it, lips and all: the front
  // of the lower lip hides the teeth behind it.
  std::map<std::pair<int64_t, int64_t>, double> front;  // (cell x, cell y) -> max z
  auto cell = [&](int64_t i) {
    return std::make_pair(int64_t(std::floor((V(i, 0) - c.x()) / r)), int64_t(std::floor((V(i, 1) - c.y()) / r)));
  };
  std::vector<int32_t> region;
  for (int64_t i = 0; i < V.rows(); ++i) {
    const double x = V(i, 0) - c.x(), y = V(i, 1), z = V(i, 2);
    if (z < back || std::abs(x) > half + r || y > top + r || y < bottom - r) continue;
    const auto key = cell(i);
    auto it = front.find(key);
    if (it == front.end())
      front.emplace(key, z);
    else
      it->second = std::max(it->second, z);
    if (!is_lip[size_t(i)] && std::abs(x) < half && y <= top && y >= bottom) region.push_back(int32_t(i));
  }
  for (int32_t i : region) {
    const auto [cx, cy] = cell(i);
    double zmax = -1e300;
    for (int64_t dx = -1; dx <= 1; ++dx)
      for (int64_t dy = -1; dy <= 1; ++dy) {
        auto it = front.find({cx + dx, cy + dy});
        if (it != front.end()) zmax = std::max(zmax, it->second);
      }
    if (V(i, 2) < zmax - cfg.chin_front_depth * W) continue;  // behind the surface
    const double dx = (V(i, 0) - c.x()) / half;
    const double depth = ((c.y() - V(i, 1)) / W - cfg.chin_top) / cfg.chin_ramp;  // 0 at the region's top
    idx.push_back(i);
    w.push_back((1 - dx * dx) * smoothstep01(depth));
  }
  normalise(idx, w);
}

/// Sum of weights[j] * d[idx[j]][axis] as (flat index, coefficient) terms, scaled.
void add_terms(std::vector<std::pair<int64_t, double>>& terms, const std::vector<int32_t>& idx,
               const std::vector<double>& w, int axis, double scale) {
  for (size_t j = 0; j < idx.size(); ++j) terms.emplace_back(int64_t(idx[j]) * 3 + axis, w[j] * scale);
}

}  // namespace

const char* measure_name(int m) {
  require(m >= 0 && m < kMeasures, "measure_name: measure " + std::to_string(m) + " is out of range [0, " +
                                       std::to_string(int(kMeasures)) + ")");
  return kNames[size_t(m)];
}

void LandmarkConfig::validate() const {
  auto positive = [](double v, const char* name) {
    require(std::isfinite(v) && v > 0, std::string("LandmarkConfig.") + name + " must be a positive fraction of the "
                                           "mouth width, got " + std::to_string(v));
  };
  positive(corner_band, "corner_band");
  positive(centre_band, "centre_band");
  positive(line_tolerance, "line_tolerance");
  positive(lip_falloff, "lip_falloff");
  positive(chin_top, "chin_top");
  positive(chin_bottom, "chin_bottom");
  positive(chin_ramp, "chin_ramp");
  positive(chin_half_width, "chin_half_width");
  positive(chin_max_depth, "chin_max_depth");
  positive(chin_front_radius, "chin_front_radius");
  positive(chin_front_depth, "chin_front_depth");
  require(corner_band < 0.5, "LandmarkConfig.corner_band must be below 0.5 (half the mouth width)");
  require(centre_band < 0.5, "LandmarkConfig.centre_band must be below 0.5 (half the mouth width)");
  require(chin_bottom > chin_top, "LandmarkConfig.chin_bottom must be larger than chin_top");
}

MouthLandmarks mouth_landmarks(const MatR<float>& rest, const std::vector<int32_t>& lips_in,
                               const LandmarkConfig& cfg) {
  cfg.validate();
  require(rest.cols() == 3 && rest.rows() > 0, "mouth_landmarks: the rest vertices must be N x 3 with N > 0");
  for (int64_t i = 0; i < rest.rows(); ++i)
    require(rest.row(i).allFinite(), "mouth_landmarks: rest vertex " + std::to_string(i) + " is not finite");
  std::vector<int32_t> lips = lips_in;
  for (int32_t i : lips)
    require(i >= 0 && i < rest.rows(), "mouth_landmarks: lip vertex " + std::to_string(i) +
                                           " is out of range for a mesh of " + std::to_string(rest.rows()) +
                                           " vertices");
  std::sort(lips.begin(), lips.end());
  lips.erase(std::unique(lips.begin(), lips.end()), lips.end());
  require(lips.size() >= 6, "mouth_landmarks: need at least 6 distinct lip vertices (the mouth's boundary loop or "
                            "a group painted over both lips), got " + std::to_string(lips.size()));

  double xmin = 1e300, xmax = -1e300;
  for (int32_t i : lips) {
    xmin = std::min(xmin, double(rest(i, 0)));
    xmax = std::max(xmax, double(rest(i, 0)));
  }
  const double W = xmax - xmin;
  const double extent = (rest.colwise().maxCoeff() - rest.colwise().minCoeff()).cast<double>().maxCoeff();
  require(W > 1e-9 * extent && W > 0, "mouth_landmarks: the lip vertices have no width in x: is the mesh in the "
                                      "canonical frame (x to the character's left, y up, face towards +z)?");
  MouthLandmarks lm;
  lm.width = W;
  find_corner(rest, lips, xmax, cfg.corner_band * W, +1, lm.left_corner, lm.left_weights);
  find_corner(rest, lips, xmin, cfg.corner_band * W, -1, lm.right_corner, lm.right_weights);
  const Eigen::Vector3d cl = corner_point(rest, lm.left_corner, lm.left_weights);
  const Eigen::Vector3d cr = corner_point(rest, lm.right_corner, lm.right_weights);

  // The lip line through the two corner points (in x, y); its upward normal n.
  Eigen::Vector2d n(-(cl.y() - cr.y()), cl.x() - cr.x());
  n.normalize();
  const Eigen::Vector2d mid(0.5 * (cl.x() + cr.x()), 0.5 * (cl.y() + cr.y()));
  const double band = cfg.centre_band * W, tol = cfg.line_tolerance * W, fall = cfg.lip_falloff * W;
  for (int32_t i : lips) {
    const double dx = (rest(i, 0) - mid.x()) / band;
    if (std::abs(dx) >= 1) continue;
    const double offset = n.dot(Eigen::Vector2d(rest(i, 0) - mid.x(), rest(i, 1) - mid.y()));
    const double w = (1 - dx * dx) * smoothstep01(std::abs(offset) / tol) * std::exp(-std::pow(offset / fall, 2));
    if (w <= 0) continue;
    (offset > 0 ? lm.upper : lm.lower).push_back(i);
    (offset > 0 ? lm.upper_weights : lm.lower_weights).push_back(w);
  }
  normalise(lm.upper, lm.upper_weights);
  normalise(lm.lower, lm.lower_weights);
  const char* both = " of the line through the mouth corners, near the middle of the mouth: pass vertices of both "
                     "lips (the mouth's boundary loop, or a group painted over both lips) of a y-up head";
  require(!lm.upper.empty(), std::string("mouth_landmarks: no lip vertex above") + both);
  require(!lm.lower.empty(), std::string("mouth_landmarks: no lip vertex below") + both);

  double z = 0;
  for (size_t j = 0; j < lm.upper.size(); ++j) z += 0.5 * lm.upper_weights[j] * rest(lm.upper[j], 2);
  for (size_t j = 0; j < lm.lower.size(); ++j) z += 0.5 * lm.lower_weights[j] * rest(lm.lower[j], 2);
  lm.centre = Eigen::Vector3d(mid.x(), mid.y(), z);

  std::vector<char> is_lip(size_t(rest.rows()), 0);
  for (int32_t i : lips) is_lip[size_t(i)] = 1;
  find_chin(rest, is_lip, lm.centre, W, cfg, lm.chin, lm.chin_weights);
  require(!lm.chin.empty(),
          "mouth_landmarks: no chin vertex found " + std::to_string(cfg.chin_top) + " to " +
              std::to_string(cfg.chin_bottom) + " mouth widths below the mouth, on the front of the face: is the "
              "mesh in the canonical frame (y up, face towards +z) and does it include the chin?");
  return lm;
}

MatR<float> measure(const MouthLandmarks& lm, const float* displacement, int64_t frames, int64_t num_vertices) {
  require(std::isfinite(lm.width) && lm.width > 0, "measure: the landmarks are empty: build them with mouth_landmarks");
  require(frames >= 0, "measure: the frame count must not be negative");
  require(num_vertices > 0, "measure: the displacements must have at least one vertex");
  const std::vector<int32_t>* sets[] = {&lm.upper, &lm.lower, &lm.left_corner, &lm.right_corner, &lm.chin};
  const std::vector<double>* weights[] = {&lm.upper_weights, &lm.lower_weights, &lm.left_weights,
                                          &lm.right_weights, &lm.chin_weights};
  for (int s = 0; s < 5; ++s) {
    require(!sets[s]->empty() && sets[s]->size() == weights[s]->size(),
            "measure: the landmarks are incomplete: build them with mouth_landmarks");
    for (int32_t i : *sets[s])
      require(i >= 0 && i < num_vertices, "measure: landmark vertex " + std::to_string(i) +
                                              " is out of range for displacements of " +
                                              std::to_string(num_vertices) + " vertices (another mesh?)");
  }
  const double s = 1.0 / lm.width;
  // Each measure as a fixed list of (flat index, coefficient): linear by construction.
  std::array<std::vector<std::pair<int64_t, double>>, kMeasures> terms;
  add_terms(terms[kLipGap], lm.upper, lm.upper_weights, 1, s);
  add_terms(terms[kLipGap], lm.lower, lm.lower_weights, 1, -s);
  add_terms(terms[kMouthWidth], lm.left_corner, lm.left_weights, 0, s);
  add_terms(terms[kMouthWidth], lm.right_corner, lm.right_weights, 0, -s);
  add_terms(terms[kProtrusion], lm.upper, lm.upper_weights, 2, 0.5 * s);
  add_terms(terms[kProtrusion], lm.lower, lm.lower_weights, 2, 0.5 * s);
  add_terms(terms[kJawDrop], lm.chin, lm.chin_weights, 1, -s);
  add_terms(terms[kUpperLipRaise], lm.upper, lm.upper_weights, 1, s);
  add_terms(terms[kLowerLipDrop], lm.lower, lm.lower_weights, 1, -s);
  add_terms(terms[kCornerHeight], lm.left_corner, lm.left_weights, 1, 0.5 * s);
  add_terms(terms[kCornerHeight], lm.right_corner, lm.right_weights, 1, 0.5 * s);
  add_terms(terms[kCornerAsymmetry], lm.left_corner, lm.left_weights, 1, s);
  add_terms(terms[kCornerAsymmetry], lm.right_corner, lm.right_weights, 1, -s);
  add_terms(terms[kMouthShift], lm.left_corner, lm.left_weights, 0, 0.5 * s);
  add_terms(terms[kMouthShift], lm.right_corner, lm.right_weights, 0, 0.5 * s);

  MatR<float> out(frames, int64_t(kMeasures));
  for (int64_t f = 0; f < frames; ++f) {
    const float* d = displacement + f * num_vertices * 3;
    for (int m = 0; m < kMeasures; ++m) {
      double v = 0;
      for (const auto& [i, c] : terms[size_t(m)]) v += c * double(d[i]);
      require(std::isfinite(v), "measure: frame " + std::to_string(f) +
                                    " has a non-finite displacement at a mouth vertex");
      out(f, m) = float(v);
    }
  }
  return out;
}

}  // namespace gdpnet::retarget
