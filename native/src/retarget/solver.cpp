// The bounded least-squares retargeting solver; see gdpnet/retarget/solver.h for the
// objective and the algorithm, frame_qp.h for one frame's solve and anderson.h for the
// acceleration.
#include "gdpnet/retarget/solver.h"

#include "retarget/anderson.h"
#include "retarget/frame_qp.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace gdpnet::retarget {

namespace {

using detail::Anderson;
using detail::FrameCache;
using detail::FrameMatrix;
using detail::FrameQP;
using detail::FrameScratch;

/// Grids are coarsened while they have at least twice this many frames.
constexpr int64_t kCoarsestFrames = 64;
/// Newton matrix inverses are kept per frame only while they take at most this many bytes.
constexpr double kMaxInverseBytes = 256.0 * 1024 * 1024;

/// The problem the sweeps see: the kept measures (omega > 0) scaled by sqrt(omega), the
/// active keys (nonzero effect) only.
struct Reduced {
  FrameMatrix A;                   // (M, K) padded
  std::vector<int> keys;           // active key -> column of the caller's effects
  std::vector<int> rows;           // kept measure -> row of the caller's effects
  std::vector<double> sqrt_omega;  // per kept measure
  double mu = 0;
};

/// One time grid: weighted targets b (T, M), per-frame data weights rho (T) and the
/// smoothness weight. Level 0 is the caller's frames; each coarser level merges pairs.
struct Grid {
  int64_t T = 0;
  MatR<double> b;
  std::vector<double> rho;
  double lambda = 0;
};

/// What the frame solves keep between sweeps: multipliers y (T, M) and each frame's
/// FrameCache (its Newton matrix inverse, kept while there is room).
struct FrameMemory {
  MatR<double> y;
  std::vector<uint8_t> free, valid, updates;
  std::vector<double> inverse;
  bool keep_inverses = false;

  FrameMemory(const FrameMatrix& A, int64_t T)
      : y(T, A.M), free(size_t(T) * size_t(A.Kp), 0), valid(size_t(T), 0), updates(size_t(T), 0),
        keep_inverses(double(T) * double(detail::packed_size(A.M)) * sizeof(double) <= kMaxInverseBytes) {
    if (keep_inverses) inverse.assign(size_t(T) * size_t(detail::packed_size(A.M)), 0.0);
  }

  FrameCache cache(const FrameMatrix& A, int64_t t) {
    return {free.data() + t * A.Kp, keep_inverses ? inverse.data() + t * detail::packed_size(A.M) : nullptr,
            valid.data() + t, updates.data() + t};
  }
};

/// Asks the memory system for `bytes` from `p` ahead of use.
void prefetch(const void* p, size_t bytes) {
  const char* c = static_cast<const char*>(p);
  for (size_t off = 0; off < bytes; off += 64) __builtin_prefetch(c + off);
}

/// dst := src (n values); returns the largest |change|.
double assign_and_measure(const double* src, double* dst, int n) {
  double largest = 0;
#pragma omp simd reduction(max : largest)
  for (int i = 0; i < n; ++i) {
    largest = std::max(largest, std::abs(src[i] - dst[i]));
    dst[i] = src[i];
  }
  return largest;
}

struct SweepResult {
  double change = 0;     ///< largest weight change
  double objective = 0;  ///< the grid's objective after a backward sweep
};

/// One Gauss-Seidel pass over the frames, forward or backward: each frame solved exactly
/// with its neighbours held. A backward pass also sums the objective: when frame t is
/// done, frames t and t + 1 are final.
template <int MP>
SweepResult sweep(const Reduced& P, const Grid& g, MatR<double>& W, FrameMemory& mem, FrameScratch& s,
                  bool forward) {
  const int K = P.A.K;
  const int64_t packed = detail::packed_size(P.A.M);
  constexpr int64_t kAhead = 4;  // frames: the per-frame data streams from memory
  SweepResult out;
  for (int64_t i = 0; i < g.T; ++i) {
    const int64_t t = forward ? i : g.T - 1 - i;
    if (i + kAhead < g.T) {
      const int64_t u = forward ? t + kAhead : t - kAhead;
      if (mem.keep_inverses) prefetch(mem.inverse.data() + u * packed, size_t(packed) * sizeof(double));
      prefetch(mem.y.row(u).data(), size_t(P.A.M) * sizeof(double));
      prefetch(g.b.row(u).data(), size_t(P.A.M) * sizeof(double));
      prefetch(W.row(u).data(), size_t(K) * sizeof(double));
      prefetch(mem.free.data() + u * P.A.Kp, size_t(P.A.Kp));
    }
    const double* prev = t > 0 ? W.row(t - 1).data() : nullptr;
    const double* next = t + 1 < g.T ? W.row(t + 1).data() : nullptr;
    const int neighbours = (prev != nullptr) + (next != nullptr);
    const double rho = g.rho[size_t(t)];
    const double c = rho * P.mu + neighbours * g.lambda;
    const double pull = g.lambda / c;
    for (int k = 0; k < K; ++k) s.z[size_t(k)] = pull * ((prev ? prev[k] : 0.0) + (next ? next[k] : 0.0));
    FrameQP<MP>::solve(P.A, c, rho, g.b.row(t).data(), mem.y.row(t).data(), mem.cache(P.A, t), s);
    double* w = W.row(t).data();
    out.change = std::max(out.change, assign_and_measure(s.w.data(), w, K));
    if (!forward) {
      FrameQP<MP>::fit_residual(P.A, w, g.b.row(t).data(), s.F.data());
      double f = 0, ww = 0, dd = 0;
      for (int m = 0; m < P.A.M; ++m) f += s.F[size_t(m)] * s.F[size_t(m)];
      for (int k = 0; k < K; ++k) ww += w[k] * w[k];
      if (next)
        for (int k = 0; k < K; ++k) dd += (w[k] - next[k]) * (w[k] - next[k]);
      out.objective += rho * (f + P.mu * ww) + g.lambda * dd;
    }
  }
  return out;
}

/// The extrapolated point of an Anderson step, projected onto the box, into X (T, K), its
/// multipliers rho (A x - b) into Y (T, M); returns its objective.
template <int MP>
double extrapolate(const Reduced& P, const Grid& g, const MatR<double>& W, const Anderson& accel, MatR<double>& X,
                   MatR<double>& Y, FrameScratch& s) {
  const int K = P.A.K;
  double objective = 0;
  for (int64_t t = 0; t < g.T; ++t) {
    double* x = X.row(t).data();
    std::copy(W.row(t).data(), W.row(t).data() + K, x);
    accel.correct(t * K, K, x);
    double ww = 0, dd = 0, f = 0;
    for (int k = 0; k < K; ++k) {
      x[k] = std::min(1.0, std::max(0.0, x[k]));
      ww += x[k] * x[k];
    }
    if (t > 0) {
      const double* prev = X.row(t - 1).data();
      for (int k = 0; k < K; ++k) dd += (x[k] - prev[k]) * (x[k] - prev[k]);
    }
    FrameQP<MP>::fit_residual(P.A, x, g.b.row(t).data(), s.F.data());
    const double rho = g.rho[size_t(t)];
    for (int m = 0; m < P.A.M; ++m) {
      f += s.F[size_t(m)] * s.F[size_t(m)];
      Y(t, m) = rho * s.F[size_t(m)];
    }
    objective += rho * (f + P.mu * ww) + g.lambda * dd;
  }
  return objective;
}

struct GridResult {
  int sweeps = 0;
  bool converged = false;
};

/// Symmetric sweeps on one grid from W until the largest change is below tolerance, each
/// followed by an Anderson extrapolation that is kept when it lowers the objective.
template <int MP>
GridResult solve_grid(const Reduced& P, const Grid& g, MatR<double>& W, const SolveConfig& cfg, bool report,
                      const ProgressFn& progress, const CancelFn& cancel) {
  FrameMemory mem(P.A, g.T);
  {
    MatR<double> R;
    R.noalias() = W * P.A.rows.topLeftCorner(P.A.M, P.A.K).transpose();
    R -= g.b;
    for (int64_t t = 0; t < g.T; ++t) mem.y.row(t) = g.rho[size_t(t)] * R.row(t);
  }
  FrameScratch s(P.A);
  Anderson accel(cfg.acceleration_memory, W.size());
  MatR<double> start, X(W.rows(), W.cols()), Y(g.T, P.A.M);
  GridResult out;
  for (int it = 0; it < cfg.max_sweeps; ++it) {
    if (cfg.acceleration_memory > 0) start = W;
    const SweepResult fwd = sweep<MP>(P, g, W, mem, s, true);
    const SweepResult bwd = sweep<MP>(P, g, W, mem, s, false);
    out.sweeps = it + 1;
    if (report && progress) progress(out.sweeps, cfg.max_sweeps);
    if (cancel && cancel()) throw Cancelled("retargeting cancelled");
    if (std::max(fwd.change, bwd.change) < cfg.tolerance) {
      out.converged = true;
      break;
    }
    if (!accel.record(W.data(), start.data())) continue;
    if (extrapolate<MP>(P, g, W, accel, X, Y, s) < bwd.objective) {
      W.swap(X);
      mem.y.swap(Y);
    } else {
      accel.reset();
    }
  }
  return out;
}

GridResult solve_grid_padded(const Reduced& P, const Grid& g, MatR<double>& W, const SolveConfig& cfg, bool report,
                             const ProgressFn& progress, const CancelFn& cancel) {
  switch (P.A.Mp) {
    case 4: return solve_grid<4>(P, g, W, cfg, report, progress, cancel);
    case 8: return solve_grid<8>(P, g, W, cfg, report, progress, cancel);
    case 12: return solve_grid<12>(P, g, W, cfg, report, progress, cancel);
    case 16: return solve_grid<16>(P, g, W, cfg, report, progress, cancel);
    case 32: return solve_grid<32>(P, g, W, cfg, report, progress, cancel);
    default: return solve_grid<64>(P, g, W, cfg, report, progress, cancel);
  }
}

/// The next coarser grid: frames 2c and 2c + 1 merged (data weights added, targets
/// averaged with them), smoothness halved (a linear ramp then costs the same on both).
Grid coarsen(const Grid& fine) {
  Grid g;
  g.T = (fine.T + 1) / 2;
  g.b.resize(g.T, fine.b.cols());
  g.rho.resize(size_t(g.T));
  for (int64_t c = 0; c < g.T; ++c) {
    const int64_t a = 2 * c, b = std::min(2 * c + 1, fine.T - 1);
    const double ra = fine.rho[size_t(a)], rb = b != a ? fine.rho[size_t(b)] : 0.0;
    g.rho[size_t(c)] = ra + rb;
    g.b.row(c) = (ra * fine.b.row(a) + rb * fine.b.row(b)) / (ra + rb);
  }
  g.lambda = 0.5 * fine.lambda;
  return g;
}

/// Coarse weights (Tc, K) interpolated linearly onto T fine frames (coarse frame c sits
/// between fine frames 2c and 2c + 1). Convex combinations: stays in the box.
MatR<double> prolong(const MatR<double>& coarse, int64_t T) {
  const int64_t Tc = coarse.rows();
  MatR<double> fine(T, coarse.cols());
  for (int64_t t = 0; t < T; ++t) {
    const double pos = std::clamp((double(t) - 0.5) / 2.0, 0.0, double(Tc - 1));
    const int64_t c0 = std::min(int64_t(pos), Tc - 1), c1 = std::min(c0 + 1, Tc - 1);
    const double a = pos - double(c0);
    fine.row(t) = (1 - a) * coarse.row(c0) + a * coarse.row(c1);
  }
  return fine;
}

/// The kept measures and active keys of `effects`, weighted by sqrt(omega).
Reduced reduce(const MatR<double>& effects, const SolveConfig& cfg) {
  Reduced P;
  const int64_t M = effects.rows(), K = effects.cols();
  for (int64_t m = 0; m < M; ++m) {
    const double om = cfg.measure_weights.empty() ? 1.0 : cfg.measure_weights[size_t(m)];
    if (om > 0) {
      P.rows.push_back(int(m));
      P.sqrt_omega.push_back(std::sqrt(om));
    }
  }
  std::vector<double> norms(size_t(K), 0.0);
  double largest = 0;
  for (int64_t k = 0; k < K; ++k) {
    double sq = 0;
    for (size_t r = 0; r < P.rows.size(); ++r) sq += std::pow(P.sqrt_omega[r] * effects(P.rows[r], k), 2);
    norms[size_t(k)] = std::sqrt(sq);
    largest = std::max(largest, norms[size_t(k)]);
  }
  for (int64_t k = 0; k < K; ++k)
    if (norms[size_t(k)] > 0 && norms[size_t(k)] > cfg.min_effect * largest) P.keys.push_back(int(k));
  MatR<double> A(P.rows.size(), P.keys.size());
  for (int64_t r = 0; r < A.rows(); ++r)
    for (int64_t k = 0; k < A.cols(); ++k)
      A(r, k) = P.sqrt_omega[size_t(r)] * effects(P.rows[size_t(r)], P.keys[size_t(k)]);
  P.A = FrameMatrix(A);
  P.mu = cfg.ridge;
  return P;
}

}  // namespace

void SolveConfig::validate() const {
  require(std::isfinite(smoothness) && smoothness >= 0,
          "SolveConfig.smoothness must be >= 0 (0 fits every frame on its own), got " + std::to_string(smoothness));
  require(std::isfinite(ridge) && ridge > 0,
          "SolveConfig.ridge must be > 0 (a small value such as 1e-4 makes the optimum unique), got " +
              std::to_string(ridge));
  for (size_t m = 0; m < measure_weights.size(); ++m)
    require(std::isfinite(measure_weights[m]) && measure_weights[m] >= 0,
            "SolveConfig.measure_weights[" + std::to_string(m) + "] must be finite and >= 0");
  require(measure_weights.empty() ||
              std::any_of(measure_weights.begin(), measure_weights.end(), [](double w) { return w > 0; }),
          "SolveConfig.measure_weights are all 0: at least one measure must count");
  for (size_t t = 0; t < frame_weights.size(); ++t)
    require(std::isfinite(frame_weights[t]) && frame_weights[t] > 0 && frame_weights[t] <= 1e6,
            "SolveConfig.frame_weights[" + std::to_string(t) + "] must be in (0, 1e6]");
  require(max_sweeps >= 1, "SolveConfig.max_sweeps must be at least 1, got " + std::to_string(max_sweeps));
  require(std::isfinite(tolerance) && tolerance > 0,
          "SolveConfig.tolerance must be > 0, got " + std::to_string(tolerance));
  require(acceleration_memory >= 0 && acceleration_memory <= 20,
          "SolveConfig.acceleration_memory must be in [0, 20], got " + std::to_string(acceleration_memory));
  require(std::isfinite(min_effect) && min_effect >= 0 && min_effect < 1,
          "SolveConfig.min_effect must be in [0, 1), got " + std::to_string(min_effect));
}

double objective(const MatR<double>& effects, const MatR<float>& targets, const MatR<float>& weights,
                 const SolveConfig& cfg) {
  require(weights.rows() == targets.rows() && weights.cols() == effects.cols() && targets.cols() == effects.rows(),
          "objective: weights must be T x K for effects M x K and targets T x M");
  require(cfg.measure_weights.empty() || int64_t(cfg.measure_weights.size()) == effects.rows(),
          "objective: measure_weights must have one value per measure");
  require(cfg.frame_weights.empty() || int64_t(cfg.frame_weights.size()) == weights.rows(),
          "objective: frame_weights must have one value per frame");
  const MatR<double> W = weights.cast<double>();
  const MatR<double> R = W * effects.transpose() - targets.cast<double>();
  VecX<double> omega = VecX<double>::Ones(effects.rows());
  if (!cfg.measure_weights.empty()) omega = CMapV<double>(cfg.measure_weights.data(), effects.rows());
  VecX<double> rho = VecX<double>::Ones(W.rows());
  if (!cfg.frame_weights.empty()) rho = CMapV<double>(cfg.frame_weights.data(), W.rows());
  double f = rho.dot(R.array().square().matrix() * omega + cfg.ridge * W.rowwise().squaredNorm());
  if (W.rows() > 1) f += cfg.smoothness * (W.bottomRows(W.rows() - 1) - W.topRows(W.rows() - 1)).squaredNorm();
  return f;
}

SolveResult solve_weights(const MatR<double>& effects, const MatR<float>& targets, const SolveConfig& cfg,
                          const ProgressFn& progress, const CancelFn& cancel) {
  cfg.validate();
  const int64_t M = effects.rows(), K = effects.cols(), T = targets.rows();
  require(M >= 1 && K >= 1, "solve_weights: effects must be M x K with M, K >= 1 (measures by keys)");
  require(T >= 1, "solve_weights: targets must have at least one frame");
  require(targets.cols() == M, "solve_weights: targets have " + std::to_string(targets.cols()) +
                                   " measures per frame but effects have " + std::to_string(M));
  require(cfg.measure_weights.empty() || int64_t(cfg.measure_weights.size()) == M,
          "SolveConfig.measure_weights has " + std::to_string(cfg.measure_weights.size()) +
              " values, expected one per measure (" + std::to_string(M) + ")");
  require(cfg.frame_weights.empty() || int64_t(cfg.frame_weights.size()) == T,
          "SolveConfig.frame_weights has " + std::to_string(cfg.frame_weights.size()) +
              " values, expected one per frame (" + std::to_string(T) + ")");
  require(effects.allFinite(), "solve_weights: effects contain non-finite values");
  for (int64_t t = 0; t < T; ++t)
    require(targets.row(t).allFinite(), "solve_weights: the targets of frame " + std::to_string(t) + " are not finite");
  int64_t kept = 0;
  for (int64_t m = 0; m < M; ++m) kept += cfg.measure_weights.empty() || cfg.measure_weights[size_t(m)] > 0;
  require(kept <= detail::kMaxMeasures, "solve_weights: at most " + std::to_string(detail::kMaxMeasures) +
                                            " measures (of nonzero weight) are supported, got " + std::to_string(kept));

  const Reduced P = reduce(effects, cfg);
  SolveResult result;
  result.weights = MatR<float>::Zero(T, K);
  if (P.A.K == 0) {  // no key moves a measure: every weight stays 0
    result.converged = true;
    result.objective = objective(effects, targets, result.weights, cfg);
    return result;
  }
  std::vector<Grid> grids(1);
  grids[0].T = T;
  grids[0].b.resize(T, P.A.M);
  for (int r = 0; r < P.A.M; ++r)
    grids[0].b.col(r) = P.sqrt_omega[size_t(r)] * targets.col(P.rows[size_t(r)]).cast<double>();
  if (cfg.frame_weights.empty())
    grids[0].rho.assign(size_t(T), 1.0);
  else
    grids[0].rho = cfg.frame_weights;
  grids[0].lambda = cfg.smoothness;
  while (cfg.multilevel && cfg.smoothness > 0 && grids.back().T >= 2 * kCoarsestFrames)
    grids.push_back(coarsen(grids.back()));
  MatR<double> W = MatR<double>::Zero(grids.back().T, P.A.K);
  for (size_t l = grids.size(); l-- > 0;) {
    if (l + 1 < grids.size()) W = prolong(W, grids[l].T);
    const GridResult r = solve_grid_padded(P, grids[l], W, cfg, l == 0, progress, cancel);
    if (l == 0) {
      result.sweeps = r.sweeps;
      result.converged = r.converged;
    } else {
      result.coarse_sweeps += r.sweeps;
    }
  }
  for (int k = 0; k < P.A.K; ++k) result.weights.col(P.keys[size_t(k)]) = W.col(k).cast<float>();
  result.objective = objective(effects, targets, result.weights, cfg);
  return result;
}

}  // namespace gdpnet::retarget
