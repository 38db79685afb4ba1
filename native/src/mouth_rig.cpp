#include "gdpnet/mouth_rig.h"

#include <algorithm>
#include <cmath>

namespace gdpnet::rig {

namespace {
// Smooth falloff: 1 at r = 0, 0 at r >= 1 (C1 continuous).
double falloff(double r) {
  if (r >= 1) return 0;
  const double t = 1 - r * r;
  return t * t;
}
}  // namespace

MouthRig::MouthRig(const MatR<float>& V, const std::vector<int32_t>& loop, const RigConfig& cfg)
    : V_(V), cfg_(cfg) {
  require(V.cols() == 3 && V.rows() > 0, "mouth rig: vertices must be #V by 3");
  require(loop.size() >= 6, "mouth rig: the mouth loop needs at least 6 vertices, got " + std::to_string(loop.size()));
  for (int32_t i : loop)
    require(i >= 0 && i < V.rows(), "mouth rig: mouth loop index " + std::to_string(i) + " is out of range");
  centre_.setZero();
  double xmin = 1e30, xmax = -1e30;
  for (int32_t i : loop) {
    centre_ += V.row(i).cast<double>().transpose();
    xmin = std::min(xmin, double(V(i, 0)));
    xmax = std::max(xmax, double(V(i, 0)));
  }
  centre_ /= double(loop.size());
  half_width_ = 0.5 * (xmax - xmin);
  require(half_width_ > 0, "mouth rig: the mouth loop has no width");
  for (int32_t i : loop) (V(i, 1) >= centre_.y() ? upper_ : lower_).push_back(i);
  require(!upper_.empty() && !lower_.empty(), "mouth rig: could not tell the upper lip from the lower lip");
  const int64_t n = V.rows();
  w_lip_.resize(size_t(n));
  w_jaw_.resize(size_t(n));
  side_.resize(size_t(n));
  const double hw = half_width_;
  for (int64_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = V.row(i).cast<double>().transpose() - centre_;
    // lips: an ellipsoid around the mouth, flatter vertically, only the front of the face
    // (corners at dx = hw sit at r = 0.55: they move too)
    const double rl = std::sqrt(std::pow(p.x() / (cfg.lip_falloff * 2.0 * hw), 2) +
                                std::pow(p.y() / (cfg.lip_falloff * 0.8 * hw), 2) +
                                std::pow(p.z() / (cfg.lip_falloff * 1.6 * hw), 2));
    w_lip_[size_t(i)] = float(falloff(rl));
    side_[size_t(i)] = p.y() >= 0 ? 1.f : -1.f;
    // lower face: below the mouth line (the lower lip already mostly, the upper lip hardly)
    const double below = p.y() < 0 ? std::clamp(0.5 - p.y() / 0.004, 0.0, 1.0)
                                    : std::clamp(0.5 - p.y() / 0.002, 0.0, 1.0);
    const double rj = std::sqrt(std::pow(p.x() / (cfg.jaw_falloff * 2 * hw), 2) +
                                std::pow(p.y() / (cfg.jaw_falloff * 2.6 * hw), 2) +
                                std::pow(std::min(0.0, p.z()) / (cfg.jaw_falloff * 2.2 * hw), 2));
    w_jaw_[size_t(i)] = float(below * below * (3 - 2 * below) * falloff(rj));
  }
}

MatR<float> MouthRig::displacement(const articulation::Target& a) const {
  using namespace articulation;
  const int64_t n = V_.rows();
  MatR<float> d = MatR<float>::Zero(n, 3);
  // Jaw: rotation about a transverse (x) axis 9 cm behind and 2 cm above the mouth; the
  // angle gives the configured opening at the lower lip. Closure holds the lips shut.
  const Eigen::Vector3d pivot = centre_ + Eigen::Vector3d(0, 0.02, -0.09);
  const double reach = (centre_ - pivot).norm();
  const double angle = double(a[kJaw]) * cfg_.jaw_max_opening_m / reach;
  const double c = std::cos(angle), s = std::sin(angle);
  for (int64_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = V_.row(i).cast<double>().transpose();
    const Eigen::Vector3d q = p - pivot;
    // rotating the lower face down: y' = y c - z s, z' = y s + z c (about +x, opening)
    Eigen::Vector3d jaw(0, q.y() * c - q.z() * s - q.y(), q.y() * s + q.z() * c - q.z());
    const double wl = w_lip_[size_t(i)], wj = w_jaw_[size_t(i)], side = side_[size_t(i)];
    const double hold = 1.0 - double(a[kClose]) * wl;  // closure cancels the jaw at the lips
    Eigen::Vector3d v = wj * hold * jaw;
    const double dx = p.x() - centre_.x();
    v.x() += wl * dx * (-cfg_.round_fraction * a[kRound] + cfg_.spread_fraction * a[kSpread]);
    v.z() += wl * (cfg_.protrusion_m * a[kProtrude] - 0.25 * cfg_.protrusion_m * a[kSpread]);
    // closure presses both lips towards the mouth line (1.5 mm each)
    v.y() -= wl * side * 0.0015 * a[kClose];
    if (side < 0) {  // lower lip tucked under the upper teeth
      v.y() += wl * cfg_.tuck_up_m * a[kTuck];
      v.z() -= wl * cfg_.tuck_back_m * a[kTuck];
    }
    d.row(i) = v.cast<float>().transpose();
  }
  return d;
}

void MouthRig::animate(const MatR<float>& track, float* out) const {
  require(track.cols() == articulation::kChannels, "mouth rig: the track must have 6 columns");
  const int64_t n = V_.rows();
  for (int64_t f = 0; f < track.rows(); ++f) {
    articulation::Target a;
    for (int c = 0; c < articulation::kChannels; ++c) a[size_t(c)] = track(f, c);
    MapR<float>(out + f * n * 3, n, 3) = V_ + displacement(a);
  }
}

double MouthRig::lip_gap(const float* verts) const {
  auto mean_y = [&](const std::vector<int32_t>& idx) {
    double s = 0, w = 0;
    for (int32_t i : idx) {
      const double dx = (V_(i, 0) - centre_.x()) / half_width_;
      const double k = std::max(0.0, 1 - dx * dx);  // weight the centre of the mouth
      s += k * verts[int64_t(i) * 3 + 1];
      w += k;
    }
    return w > 0 ? s / w : 0.0;
  };
  return mean_y(upper_) - mean_y(lower_);
}

std::vector<int32_t> MouthRig::lip_region() const {
  std::vector<int32_t> out;
  for (size_t i = 0; i < w_lip_.size(); ++i)
    if (w_lip_[i] > 0.5f) out.push_back(int32_t(i));
  return out;
}

}  // namespace gdpnet::rig
