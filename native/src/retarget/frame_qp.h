// One frame of the retargeting solver (retarget/solver.h): the box-constrained QP
//
//   minimise over w in [0, 1]^K:   c ||w - z||^2 + rho ||A w - b||^2        (A: M x K, M small)
//
// solved exactly through its dual in the M multipliers y. For fixed y the minimiser is
// w(y) = clamp(z - A^T y / c, 0, 1); the optimal y solves F(y) = A w(y) - b - y / rho = 0,
// where y = rho (A w - b). F is piecewise linear: on the piece where the set of free keys
// (0 < w < 1) is fixed, -dF/dy = S = A_F A_F^T / c + I / rho (M x M, S >= I / rho). A
// semismooth Newton step y += S^-1 F is exact when the free set does not change; otherwise
// the step goes to the maximum along it of the concave dual function
//   phi(y) = c ||w(y) - z||^2 + 2 y.(A w(y) - b) - ||y||^2 / rho      (max phi = min of the QP),
// found exactly (phi is piecewise quadratic along a line), which keeps it convergent however
// small c is (many correlated keys and a tiny ridge make the pieces very unequal).
//
// Each frame keeps its multipliers, its last free set and S^-1 for that set between
// sweeps; when a few keys join or leave the free set, S^-1 is updated by rank-one
// (Sherman-Morrison) steps instead of being computed again. A frame whose free set holds
// costs one Newton step.
//
// The kernels are instantiated for padded measure counts MP known at compile time
// (kPaddedMeasures), so that the small products stay in registers.
#pragma once

#include "gdpnet/common.h"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <utility>
#include <vector>

namespace gdpnet::retarget::detail {

/// What a key's weight is at a frame's solution.
enum KeyState : uint8_t { kAtZero = 0, kFree = 1, kAtOne = 2 };

/// The padded measure counts the kernels are instantiated for.
constexpr int kPaddedMeasures[] = {4, 8, 12, 16, 32, 64};
constexpr int kMaxMeasures = 64;

/// A (M x K) in the two padded layouts the kernels read: rows (Mp x Kp) for A^T y, columns
/// (Kp x Mp) for A w. Mp: the smallest of kPaddedMeasures >= M; Kp: K rounded up to 8.
/// The padding is zero, so padded keys stay at weight 0 and padded measures at 0.
struct FrameMatrix {
  int M = 0, K = 0, Mp = 0, Kp = 0;
  MatR<double> rows, columns;

  static int padded_measures(int M) {
    for (int p : kPaddedMeasures)
      if (p >= M) return p;
    return 0;
  }

  FrameMatrix() = default;
  /// A: M x K with 1 <= M <= kMaxMeasures.
  explicit FrameMatrix(const MatR<double>& A)
      : M(int(A.rows())), K(int(A.cols())), Mp(padded_measures(M)), Kp((K + 7) / 8 * 8),
        rows(MatR<double>::Zero(Mp, Kp)), columns(MatR<double>::Zero(Kp, Mp)) {
    rows.topLeftCorner(M, K) = A;
    columns = rows.transpose();
  }
};

/// Working memory of one frame's solve, reused for every frame (sizes Kp and Mp).
struct FrameScratch {
  std::vector<double> z, w, w_try, v, g, masked;
  std::vector<std::pair<double, double>> events;
  std::vector<double> F, d, y_try, y_scaled;
  std::vector<double> inverse;
  std::vector<uint8_t> state, state_try;
  explicit FrameScratch(const FrameMatrix& A)
      : z(size_t(A.Kp)), w(size_t(A.Kp)), w_try(size_t(A.Kp)), v(size_t(A.Kp)), g(size_t(A.Kp)),
        masked(size_t(A.Mp) * size_t(A.Kp)),
        F(size_t(A.Mp)), d(size_t(A.Mp)), y_try(size_t(A.Mp)), y_scaled(size_t(A.Mp)),
        inverse(size_t(A.Mp) * size_t(A.Mp)), state(size_t(A.Kp)), state_try(size_t(A.Kp)) {}
};

/// What a frame remembers between sweeps: the free set its S^-1 belongs to (free, Kp
/// flags), S^-1 itself (the M (M + 1) / 2 values of its lower triangle, row by row,
/// `valid` false until computed; stored packed because the sweeps stream every frame's
/// copy through memory) and how many rank-one updates it has had since it was last
/// computed from scratch (`updates`). inverse may be null: nothing is kept.
struct FrameCache {
  uint8_t* free;
  double* inverse;
  uint8_t* valid;
  uint8_t* updates;
};

/// Doubles of a packed inverse for M measures.
inline int64_t packed_size(int M) { return int64_t(M) * (M + 1) / 2; }

template <int MP>
class FrameQP {
  static_assert(MP % 4 == 0 && MP > 0 && MP <= kMaxMeasures, "MP: one of kPaddedMeasures");

 public:
  /// Solves one frame: z (s.z, Kp values, 0 beyond K), c > 0, rho > 0, b (M), y (M,
  /// start and result). The weights land in s.w.
  static void solve(const FrameMatrix& A, double c, double rho, const double* b, double* y, FrameCache cache,
                    FrameScratch& s) {
    const int M = A.M, Kp = A.Kp;
    double* inverse = s.inverse.data();  // S^-1 of the free set in cache.free, once `ready`
    bool ready = false;
    primal(A, y, s.z.data(), c, s.w.data(), s.state.data(), s.y_scaled.data());
    for (int it = 0; it < kMaxNewton; ++it) {
      match_free_set(A, s.state.data(), c, rho, cache, ready, s);
      residual(A, y, s.w.data(), b, rho, s.F.data());
      direction(inverse, s.F.data(), s.d.data());
      double slope = 0;  // F . S^-1 F: half the derivative of phi along d
      for (int m = 0; m < M; ++m) slope += s.F[size_t(m)] * s.d[size_t(m)];
      if (!(slope > 1e-300)) break;  // F = 0: solved
      for (int m = 0; m < M; ++m) s.y_try[size_t(m)] = y[m] + s.d[size_t(m)];
      primal(A, s.y_try.data(), s.z.data(), c, s.w_try.data(), s.state_try.data(), s.y_scaled.data());
      const bool exact = std::memcmp(s.state_try.data(), s.state.data(), size_t(Kp)) == 0;
      if (!exact) {  // the step leaves the piece: the best point along it instead
        const double step = best_step(A, y, s.d.data(), s.z.data(), c, rho, slope, s);
        for (int m = 0; m < M; ++m) s.y_try[size_t(m)] = y[m] + step * s.d[size_t(m)];
        primal(A, s.y_try.data(), s.z.data(), c, s.w_try.data(), s.state_try.data(), s.y_scaled.data());
      }
      std::copy(s.y_try.begin(), s.y_try.begin() + M, y);
      s.w.swap(s.w_try);
      s.state.swap(s.state_try);
      if (exact) break;
    }
  }

  /// r = A w - b (MP values, 0 beyond M) for weights w (K values).
  static void fit_residual(const FrameMatrix& A, const double* w, const double* b, double* r) {
    // four independent sums (Kp is a multiple of 8, the padded keys' columns are zero);
    // w holds K values only, so a padded key's weight is 0, never read from w
    double acc[4][MP] = {};
    const double* cols = A.columns.data();
    for (int k = 0; k < A.Kp; k += 4)
      for (int u = 0; u < 4; ++u) {
        const double wk = k + u < A.K ? w[k + u] : 0.0;
        const double* col = cols + int64_t(k + u) * MP;
#pragma omp simd
        for (int m = 0; m < MP; ++m) acc[u][m] += col[m] * wk;
      }
    for (int m = 0; m < MP; ++m) r[m] = m < A.M ? (acc[0][m] + acc[1][m]) + (acc[2][m] + acc[3][m]) - b[m] : 0.0;
  }

 private:
  static constexpr int kMaxNewton = 50;
  /// Rank-one updates of a kept inverse: at most this many per change of the free set,
  /// and this many in all before it is computed from scratch again (rounding).
  static constexpr int kMaxUpdatesPerChange = 4, kMaxUpdates = 24;

  /// Makes s.inverse S^-1 for the free set of `state`: from the cache, by rank-one
  /// updates of it where few keys changed, or from scratch.
  static void match_free_set(const FrameMatrix& A, const uint8_t* state, double c, double rho, FrameCache cache,
                             bool& ready, FrameScratch& s) {
    const int M = A.M, Kp = A.Kp;
    double* inverse = s.inverse.data();
    if (!ready && cache.inverse && *cache.valid) {
      unpack(cache.inverse, M, inverse);
      ready = true;
    }
    int changed = 0;
    if (ready)
      for (int k = 0; k < Kp; ++k) changed += int(state[k] == kFree) ^ int(cache.free[k]);
    if (ready && changed == 0) return;
    bool fresh = !ready || changed > kMaxUpdatesPerChange || *cache.updates + changed > kMaxUpdates;
    if (!fresh) {
      for (int k = 0; k < Kp && !fresh; ++k)
        if ((state[k] == kFree) != cache.free[k])
          fresh = !rank_one(A, k, state[k] == kFree ? 1.0 / c : -1.0 / c, inverse);
      *cache.updates = uint8_t(*cache.updates + changed);
    }
    if (fresh) {
      invert(A, state, c, rho, s, inverse);
      *cache.updates = 0;
    }
    for (int k = 0; k < Kp; ++k) cache.free[k] = state[k] == kFree;
    if (cache.inverse) {
      pack(inverse, M, cache.inverse);
      *cache.valid = 1;
    }
    ready = true;
  }

  /// inverse := (S + sign a_k a_k^T)^-1 by Sherman-Morrison (sign = +-1/c: key k joins or
  /// leaves the free set). False when the update would lose precision (then the caller
  /// inverts from scratch).
  static bool rank_one(const FrameMatrix& A, int k, double sign, double* inverse) {
    const double* a = A.columns.data() + int64_t(k) * MP;
    double v[MP] = {};  // S^-1 a
    for (int j = 0; j < MP; ++j) {
      const double aj = a[j];
      const double* col = inverse + j * MP;
#pragma omp simd
      for (int m = 0; m < MP; ++m) v[m] += col[m] * aj;
    }
    double q = 0;
    for (int m = 0; m < MP; ++m) q += a[m] * v[m];
    const double denominator = 1 + sign * q;
    if (!(denominator > 1e-3 * (1 + std::abs(sign) * q))) return false;
    const double scale = sign / denominator;
    for (int i = 0; i < MP; ++i) {
      const double vi = scale * v[i];
      double* row = inverse + i * MP;
#pragma omp simd
      for (int m = 0; m < MP; ++m) row[m] -= vi * v[m];
    }
    return true;
  }

  /// w = clamp(z - A^T y / c, 0, 1) and every key's state (Kp values).
  static void primal(const FrameMatrix& A, const double* y, const double* z, double c, double* w, uint8_t* state,
                     double* y_scaled) {
    const int Kp = A.Kp;
    const double inv_c = 1.0 / c;
    for (int m = 0; m < MP; ++m) y_scaled[m] = m < A.M ? y[m] * inv_c : 0.0;
    using Rows = Eigen::Matrix<double, MP, Eigen::Dynamic, Eigen::RowMajor>;
    const Eigen::Map<const Rows> rows(A.rows.data(), MP, Kp);
    MapV<double> wv(w, Kp);
    wv.noalias() = CMapV<double>(z, Kp) - rows.transpose() * Eigen::Map<const Eigen::Matrix<double, MP, 1>>(y_scaled);
    for (int k = 0; k < Kp; ++k) {  // branch-free: the side of the box is unpredictable
      const double v = w[k];
      state[k] = uint8_t(int(v > 0) + int(v >= 1));  // kAtZero, kFree, kAtOne
      w[k] = std::min(1.0, std::max(0.0, v));
    }
  }

  /// F = A w - b - y / rho (MP values, 0 beyond M).
  static void residual(const FrameMatrix& A, const double* y, const double* w, const double* b, double rho,
                       double* F) {
    fit_residual(A, w, b, F);
    const double inv_rho = 1.0 / rho;
    for (int m = 0; m < A.M; ++m) F[m] -= y[m] * inv_rho;
  }

  /// The step s > 0 that maximises phi(y + s d) exactly. Along the ray, h(s) = d . F(y + s d)
  /// (half of phi's derivative) is piecewise linear and decreasing: each key's weight
  /// w_k(s) = clamp(v_k - s g_k, 0, 1), v = z - A^T y / c, g = A^T d / c, contributes
  /// c g_k w_k(s), whose slope is -c g_k^2 while the key is free; the rest is -s ||d||^2 / rho.
  /// Walks the breakpoints in order to the root. h(0) = slope0 > 0.
  static double best_step(const FrameMatrix& A, const double* y, const double* d, const double* z, double c,
                          double rho, double slope0, FrameScratch& s) {
    const int K = A.K;
    using Rows = Eigen::Matrix<double, MP, Eigen::Dynamic, Eigen::RowMajor>;
    const Eigen::Map<const Rows> rows(A.rows.data(), MP, A.Kp);
    double* v = s.v.data();
    double* g = s.g.data();
    for (int m = 0; m < MP; ++m) s.y_scaled[size_t(m)] = m < A.M ? y[m] / c : 0.0;
    MapV<double>(v, A.Kp).noalias() =
        CMapV<double>(z, A.Kp) - rows.transpose() * Eigen::Map<const Eigen::Matrix<double, MP, 1>>(s.y_scaled.data());
    for (int m = 0; m < MP; ++m) s.y_scaled[size_t(m)] = m < A.M ? d[m] / c : 0.0;
    MapV<double>(g, A.Kp).noalias() =
        rows.transpose() * Eigen::Map<const Eigen::Matrix<double, MP, 1>>(s.y_scaled.data());
    double dd = 0;
    for (int m = 0; m < A.M; ++m) dd += d[m] * d[m];
    double slope = -dd / rho;  // h'(s) between breakpoints
    auto& events = s.events;   // (s, change of h')
    events.clear();
    for (int k = 0; k < K; ++k) {
      const double gk = g[k], vk = v[k];
      if (gk == 0) continue;
      // free while 0 < vk - s gk < 1: s between (vk - 1) / gk and vk / gk (ordered by gk's sign)
      double lo = (gk > 0 ? vk - 1 : vk) / gk, hi = (gk > 0 ? vk : vk - 1) / gk;
      const double curvature = c * gk * gk;
      if (hi <= 0) continue;  // never free ahead
      if (lo <= 0) {
        slope -= curvature;  // free now
      } else {
        events.push_back({lo, -curvature});
      }
      events.push_back({hi, curvature});
    }
    // earliest breakpoint first (a heap: the root usually comes after a few of them)
    const auto later = [](const std::pair<double, double>& a, const std::pair<double, double>& b) {
      return a.first > b.first;
    };
    std::make_heap(events.begin(), events.end(), later);
    double at = 0, h = slope0;
    for (auto end = events.end(); end != events.begin(); --end) {
      const auto [when, change] = events.front();
      const double next = h + slope * (when - at);
      if (next <= 0) break;
      h = next;
      at = when;
      slope += change;
      std::pop_heap(events.begin(), end, later);
    }
    return at + h / -slope;
  }

  /// inverse (MP x MP, row-major, symmetric) = S^-1 on the M x M block, zero elsewhere;
  /// S = A_F A_F^T / c + I / rho through its Cholesky factor: S^-1 = L^-T L^-1.
  static void invert(const FrameMatrix& A, const uint8_t* state, double c, double rho, FrameScratch& s,
                     double* inverse) {
    const int M = A.M, Kp = A.Kp;
    double* masked = s.masked.data();  // (M, Kp): A's rows on the free keys, divided by c
    const double inv_c = 1.0 / c;
    for (int i = 0; i < M; ++i) {
      const double* a = A.rows.data() + int64_t(i) * Kp;
      double* am = masked + int64_t(i) * Kp;
#pragma omp simd
      for (int k = 0; k < Kp; ++k) am[k] = state[k] == kFree ? a[k] * inv_c : 0.0;
    }
    double L[MP][MP];
    for (int i = 0; i < M; ++i)
      for (int j = 0; j <= i; ++j) {
        const double* ai = masked + int64_t(i) * Kp;
        const double* aj = A.rows.data() + int64_t(j) * Kp;
        double v = 0;
#pragma omp simd reduction(+ : v)
        for (int k = 0; k < Kp; ++k) v += ai[k] * aj[k];
        L[i][j] = v + (i == j ? 1.0 / rho : 0.0);
      }
    double inv_diag[MP];
    for (int j = 0; j < M; ++j) {
      double dj = L[j][j];
      for (int p = 0; p < j; ++p) dj -= L[j][p] * L[j][p];
      inv_diag[j] = 1.0 / std::sqrt(std::max(dj, 1e-300));
      for (int i = j + 1; i < M; ++i) {
        double v = L[i][j];
        for (int p = 0; p < j; ++p) v -= L[i][p] * L[j][p];
        L[i][j] = v * inv_diag[j];
      }
    }
    double Li[MP][MP];  // L^-1, lower triangle
    for (int i = 0; i < M; ++i) {
      for (int j = 0; j < i; ++j) {
        double v = 0;
        for (int p = j; p < i; ++p) v -= L[i][p] * Li[p][j];
        Li[i][j] = v * inv_diag[i];
      }
      Li[i][i] = inv_diag[i];
    }
    std::fill(inverse, inverse + MP * MP, 0.0);
    for (int i = 0; i < M; ++i)
      for (int j = 0; j <= i; ++j) {
        double v = 0;
        for (int p = i; p < M; ++p) v += Li[p][i] * Li[p][j];
        inverse[i * MP + j] = inverse[j * MP + i] = v;
      }
  }

  /// The lower triangle of the symmetric (MP x MP) `full`'s M x M block, row by row.
  static void pack(const double* full, int M, double* packed) {
    for (int i = 0; i < M; ++i)
      for (int j = 0; j <= i; ++j) *packed++ = full[i * MP + j];
  }

  /// The inverse of pack: `full` (MP x MP) symmetric, zero outside the M x M block.
  static void unpack(const double* packed, int M, double* full) {
    std::fill(full, full + MP * MP, 0.0);
    for (int i = 0; i < M; ++i)
      for (int j = 0; j <= i; ++j) full[i * MP + j] = full[j * MP + i] = *packed++;
  }

  /// d = S^-1 F (MP values).
  static void direction(const double* inverse, const double* F, double* d) {
    double acc[2][MP] = {};
    for (int j = 0; j < MP; j += 2)
      for (int u = 0; u < 2; ++u) {
        const double fj = F[j + u];
        const double* col = inverse + (j + u) * MP;
#pragma omp simd
        for (int m = 0; m < MP; ++m) acc[u][m] += col[m] * fj;
      }
    for (int m = 0; m < MP; ++m) d[m] = acc[0][m] + acc[1][m];
  }
};

}  // namespace gdpnet::retarget::detail
