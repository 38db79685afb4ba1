// Adam (Kingma & Ba 2015) on a flat float parameter buffer: the optimiser of both
// networks, GDPnet (model/trainer.h) and the MGCN (mgcn/mgcn.h).
//
// Step t (1-based: the t-th update since the moments were zero), per element i:
//   m_i <- beta1 m_i + (1 - beta1) g_i
//   v_i <- beta2 v_i + (1 - beta2) g_i^2
//   p_i <- p_i - lr (m_i c1) / (sqrt(v_i c2) + eps),  c1 = 1 / (1 - beta1^t), c2 = 1 / (1 - beta2^t)
// eps is added to the bias-corrected sqrt(v), outside the square root. Arithmetic is
// float except c1 and c2 (computed in double, then rounded). Every element is updated
// on its own, so results do not depend on the thread count.
#pragma once

#include "gdpnet/common.h"

#include <cstdint>

namespace gdpnet::optim {

/// Hyper-parameters of one Adam update.
struct AdamConfig {
  float learning_rate = 1e-3f;
  float beta1 = 0.9f, beta2 = 0.999f;
  float eps = 1e-8f;  ///< added to sqrt(v c2); see scaled_eps for an eps relative to the data
};

/// eps * scale for data whose squared values are of size `scale`, kept at or above
/// float's smallest normal number so that it stays a real floor.
float scaled_eps(float eps, double scale);

/// The moment estimates of n parameters and their update.
class Adam {
 public:
  Adam() = default;
  /// Zero moments for `n` parameters.
  explicit Adam(size_t n);
  /// Sets both moments back to zero (the next update is step 1 again).
  void reset();
  size_t size() const { return m_.size(); }

  /// One update of params (n) with grads (n) as step `t` (>= 1). Blocks of the buffer
  /// are spread over `threads` OpenMP threads (0: the OpenMP default).
  void update(const AdamConfig& c, int64_t t, float* params, const float* grads, int threads = 0);

  /// First and second moment estimates (n each), for checkpoints.
  AVec<float>& first_moment() { return m_; }
  AVec<float>& second_moment() { return v_; }
  const AVec<float>& first_moment() const { return m_; }
  const AVec<float>& second_moment() const { return v_; }

 private:
  AVec<float> m_, v_;
};

}  // namespace gdpnet::optim
