#include "gdpnet/synth/mouth_rig.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <unordered_map>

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
  // Closure brings the lips together: each moves by half the template's gap at the centre
  // (0.5 to 12 mm: a closed template still presses; FLAME's inner-lip gap is 17 mm).
  // The lip weight at the loop is below 1 where the loop is tall (FLAME), so divide by
  // its centre-weighted mean there.
  const double rest = lip_gap(V.data());
  double wsum = 0, wref = 0;
  for (int32_t i : loop) {
    const double dx = (V(i, 0) - centre_.x()) / half_width_;
    const double k = std::max(0.0, 1 - dx * dx);
    wref += k * w_lip_[size_t(i)];
    wsum += k;
  }
  wref = wsum > 0 ? wref / wsum : 1.0;
  require(wref > 0.05, "mouth rig: the lip weights vanish on the mouth loop");
  close_each_m_ = std::clamp(0.5 * rest / wref, 0.0005, 0.012);
  // Calibrate the jaw: the lower lip sits partly inside the jaw's soft falloff, so the
  // geometric angle opens it less than asked. Two secant steps on lip_gap(jaw = 1).
  const double pivot_reach = (Eigen::Vector3d(0, 0.02, -0.09)).norm();
  jaw_gain_ = cfg.jaw_max_opening_m / pivot_reach;
  articulation::Target open{};
  open[articulation::kJaw] = 1.f;
  for (int it = 0; it < 3; ++it) {
    const MatR<float> v = V + displacement(open);
    const double got = lip_gap(v.data()) - rest;
    require(got > 1e-5, "mouth rig: opening the jaw does not open the mouth loop (is the loop the mouth?)");
    jaw_gain_ *= cfg.jaw_max_opening_m / got;
  }
}

MatR<float> MouthRig::displacement(const articulation::Target& a) const {
  using namespace articulation;
  const int64_t n = V_.rows();
  MatR<float> d = MatR<float>::Zero(n, 3);
  // Jaw: rotation about a transverse (x) axis 9 cm behind and 2 cm above the mouth; the
  // angle gives the configured opening at the lower lip. Closure holds the lips shut.
  const Eigen::Vector3d pivot = centre_ + Eigen::Vector3d(0, 0.02, -0.09);
  const double angle = double(a[kJaw]) * jaw_gain_;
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
    // closure presses both lips towards the mouth line (they meet at the centre)
    v.y() -= wl * side * close_each_m_ * a[kClose];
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

std::vector<std::vector<int32_t>> boundary_loops(const MatR<int32_t>& F) {
  std::map<std::pair<int32_t, int32_t>, int> uses;
  for (int64_t f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int32_t a = F(f, k), b = F(f, (k + 1) % 3);
      uses[{std::min(a, b), std::max(a, b)}]++;
    }
  std::unordered_map<int32_t, std::vector<int32_t>> next;
  for (const auto& [e, n] : uses)
    if (n == 1) {
      next[e.first].push_back(e.second);
      next[e.second].push_back(e.first);
    }
  std::vector<std::vector<int32_t>> loops;
  std::unordered_map<int32_t, bool> seen;
  std::vector<int32_t> starts;
  for (const auto& kv : next) starts.push_back(kv.first);
  std::sort(starts.begin(), starts.end());  // deterministic order
  for (int32_t s : starts) {
    if (seen[s]) continue;
    std::vector<int32_t> loop;
    for (int32_t v = s; v >= 0 && !seen[v];) {  // walk along unvisited neighbours
      seen[v] = true;
      loop.push_back(v);
      int32_t nv = -1;
      for (int32_t w : next[v])
        if (!seen[w]) { nv = w; break; }
      v = nv;
    }
    loops.push_back(std::move(loop));
  }
  std::stable_sort(loops.begin(), loops.end(), [](const auto& a, const auto& b) { return a.size() > b.size(); });
  return loops;
}

std::vector<int32_t> find_mouth_loop(const MatR<float>& V, const MatR<int32_t>& F) {
  require(V.cols() == 3 && V.rows() > 0, "find_mouth_loop: vertices must be #V by 3");
  require(F.cols() == 3, "find_mouth_loop: faces must be #F by 3");
  for (int64_t i = 0; i < F.size(); ++i)
    require(F.data()[i] >= 0 && F.data()[i] < V.rows(), "find_mouth_loop: a face index is out of range");
  const auto loops = boundary_loops(F);
  const Eigen::RowVector3f lo = V.colwise().minCoeff(), hi = V.colwise().maxCoeff();
  const double extent = (hi - lo).maxCoeff();
  const double mean_z = V.col(2).cast<double>().mean();
  const std::vector<int32_t>* best = nullptr;
  double best_z = -1e300;
  for (const auto& loop : loops) {
    if (loop.size() < 6) continue;
    Eigen::Vector3d c = Eigen::Vector3d::Zero(), mn = Eigen::Vector3d::Constant(1e300), mx = -mn;
    for (int32_t i : loop) {
      const Eigen::Vector3d p = V.row(i).cast<double>().transpose();
      c += p;
      mn = mn.cwiseMin(p);
      mx = mx.cwiseMax(p);
    }
    c /= double(loop.size());
    const Eigen::Vector3d w = mx - mn;
    if (w.x() > 1.5 * w.y() && w.x() < 0.45 * extent && c.z() > mean_z && c.z() > best_z) {
      best = &loop;
      best_z = c.z();
    }
  }
  require(best != nullptr, "find_mouth_loop: no open mouth found among the mesh's " + std::to_string(loops.size()) +
                               " boundary loop(s): the mouth must be an open boundary loop, wider than tall, "
                               "at the front (+z) of a y-up head; pass the loop's vertex indices explicitly");
  return *best;
}

}  // namespace gdpnet::rig
