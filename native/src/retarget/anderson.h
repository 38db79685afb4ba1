// Anderson acceleration (type II) of a fixed-point iteration x -> g(x), used by the
// retargeting solver (retarget/solver.h) over its symmetric sweeps.
//
// The next point is g(x) - dG gamma with gamma = argmin ||f - dF gamma||, f = g(x) - x,
// over the last `memory` differences dG of g and dF of f between iterations (a
// least-squares combination of recent sweeps, like GMRES for a linear map). The history
// is kept in float (it only steers the extrapolation, which the caller keeps only when it
// lowers the objective) and is updated in one pass over memory per iteration, the dot
// products of the least-squares problem included: the vectors are large (frames x keys).
#pragma once

#include "gdpnet/common.h"

#include <Eigen/Cholesky>

#include <algorithm>
#include <cstdint>
#include <vector>

namespace gdpnet::retarget::detail {

class Anderson {
 public:
  /// memory: differences kept (0: never extrapolates); size: values of x.
  Anderson(int memory, int64_t size) : memory_(memory), size_(size), gram_(memory, memory), rhs_(memory) {
    if (memory_ > 0) {
      dG_.assign(size_t(memory_), VecX<float>(size_));
      dF_.assign(size_t(memory_), VecX<float>(size_));
      g_prev_.resize(size_);
      f_prev_.resize(size_);
      gamma_.assign(size_t(memory_), 0.0);
    }
  }

  /// Records g = g(x) for the input x (size values each) and solves for gamma. Returns
  /// false while there is nothing to extrapolate with; then correct() must not be called.
  bool record(const double* g, const double* x) {
    if (memory_ <= 0) return false;
    if (!have_prev_) {
      for (int64_t q = 0; q < size_; ++q) {
        g_prev_[q] = float(g[q]);
        f_prev_[q] = float(g[q] - x[q]);
      }
      have_prev_ = true;
      return false;
    }
    // The newest difference goes into the oldest slot once the history is full.
    if (int(order_.size()) == memory_) order_.erase(order_.begin());
    int fresh = 0;
    while (std::find(order_.begin(), order_.end(), fresh) != order_.end()) ++fresh;
    const int n = int(order_.size());  // older slots kept
    std::vector<double> cross(size_t(n), 0.0), rhs_old(size_t(n), 0.0);
    double self = 0, rhs_new = 0;
    float* dg = dG_[size_t(fresh)].data();
    float* df = dF_[size_t(fresh)].data();
    constexpr int64_t kChunk = 1024;  // the chunk's values stay in cache for the dot products
    for (int64_t q0 = 0; q0 < size_; q0 += kChunk) {
      const int64_t q1 = std::min(size_, q0 + kChunk);
      float s_self = 0, s_rhs = 0;
#pragma omp simd reduction(+ : s_self, s_rhs)
      for (int64_t q = q0; q < q1; ++q) {
        const float gq = float(g[q]), fq = float(g[q] - x[q]);
        dg[q] = gq - g_prev_[q];
        df[q] = fq - f_prev_[q];
        g_prev_[q] = gq;
        f_prev_[q] = fq;
        s_self += df[q] * df[q];
        s_rhs += df[q] * fq;
      }
      self += s_self;
      rhs_new += s_rhs;
      for (int i = 0; i < n; ++i) {
        const float* di = dF_[size_t(order_[size_t(i)])].data();
        float s_cross = 0, s_r = 0;
#pragma omp simd reduction(+ : s_cross, s_r)
        for (int64_t q = q0; q < q1; ++q) {
          s_cross += di[q] * df[q];
          s_r += di[q] * f_prev_[q];
        }
        cross[size_t(i)] += s_cross;
        rhs_old[size_t(i)] += s_r;
      }
    }
    for (int i = 0; i < n; ++i) {
      const int si = order_[size_t(i)];
      gram_(si, fresh) = gram_(fresh, si) = cross[size_t(i)];
      rhs_(si) = rhs_old[size_t(i)];
    }
    gram_(fresh, fresh) = self;
    rhs_(fresh) = rhs_new;
    order_.push_back(fresh);
    // gamma over the slots in order
    const int m = int(order_.size());
    Eigen::MatrixXd G(m, m);
    Eigen::VectorXd r(m);
    for (int i = 0; i < m; ++i) {
      r(i) = rhs_(order_[size_t(i)]);
      for (int j = 0; j < m; ++j) G(i, j) = gram_(order_[size_t(i)], order_[size_t(j)]);
    }
    if (!(G.diagonal().maxCoeff() > 0)) return false;
    G.diagonal().array() += 1e-8 * G.diagonal().maxCoeff();
    const Eigen::VectorXd gamma = G.ldlt().solve(r);
    if (!gamma.allFinite()) return false;
    std::fill(gamma_.begin(), gamma_.end(), 0.0);
    for (int i = 0; i < m; ++i) gamma_[size_t(order_[size_t(i)])] = gamma(i);
    return true;
  }

  /// out[j] -= (dG gamma)[offset + j] for j < n: the extrapolated point is g(x) corrected.
  void correct(int64_t offset, int n, double* out) const {
    for (int slot : order_) {
      const double gs = gamma_[size_t(slot)];
      const float* d = dG_[size_t(slot)].data() + offset;
      for (int j = 0; j < n; ++j) out[j] -= gs * double(d[j]);
    }
  }

  /// Forgets the history (after a rejected extrapolation).
  void reset() {
    order_.clear();
    have_prev_ = false;
  }

 private:
  int memory_;
  int64_t size_;
  bool have_prev_ = false;
  std::vector<int> order_;  // slots in use, oldest first
  std::vector<VecX<float>> dG_, dF_;
  VecX<float> g_prev_, f_prev_;
  Eigen::MatrixXd gram_;  // dF_i . dF_j by slot
  Eigen::VectorXd rhs_;   // dF_i . f by slot
  std::vector<double> gamma_;
};

}  // namespace gdpnet::retarget::detail
