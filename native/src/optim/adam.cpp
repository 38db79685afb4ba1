#include "gdpnet/optim/adam.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace gdpnet::optim {

float scaled_eps(float eps, double scale) {
  return std::max(float(double(eps) * scale), std::numeric_limits<float>::min());
}

Adam::Adam(size_t n) : m_(n, 0.f), v_(n, 0.f) {}

void Adam::reset() {
  std::fill(m_.begin(), m_.end(), 0.f);
  std::fill(v_.begin(), v_.end(), 0.f);
}

void Adam::update(const AdamConfig& c, int64_t step, float* p, const float* g, int threads) {
  const int64_t n = int64_t(m_.size());
  const double t = double(step);
  const float b1 = c.beta1, b2 = c.beta2, eps = c.eps, lr = c.learning_rate;
  const float c1 = float(1.0 / (1.0 - std::pow(double(b1), t)));
  const float c2 = float(1.0 / (1.0 - std::pow(double(b2), t)));
  float *mm = m_.data(), *vv = v_.data();
  // Blocks of 16K elements handed out dynamically (robust to a core taken by another process).
  constexpr int64_t kBlock = 16384;
  const int64_t blocks = (n + kBlock - 1) / kBlock;
  const int n_threads = threads > 0 ? threads : omp_get_max_threads();
#pragma omp parallel for schedule(dynamic, 1) num_threads(n_threads) if (blocks > 4)
  for (int64_t b = 0; b < blocks; ++b) {
    // Bounds hoisted and moments kept in locals, so that GCC vectorises the loop (with
    // IEEE vsqrtps/vdivps, given -fno-math-errno).
    const int64_t i0 = b * kBlock, i1 = std::min(n, i0 + kBlock);
    for (int64_t i = i0; i < i1; ++i) {
      const float m = b1 * mm[i] + (1.f - b1) * g[i];
      const float v = b2 * vv[i] + (1.f - b2) * g[i] * g[i];
      mm[i] = m;
      vv[i] = v;
      p[i] -= lr * (m * c1) / (std::sqrt(v * c2) + eps);
    }
  }
}

}  // namespace gdpnet::optim
