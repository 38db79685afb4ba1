#include "gdpnet/optim/init.h"

#include <cmath>

namespace gdpnet::optim {

UniformSource::UniformSource(uint64_t seed) : rng_(seed * 0x9E3779B97F4A7C15ull + 0x5EEDull) {}

double UniformSource::next() {
  return double(rng_() >> 11) * (2.0 / 9007199254740992.0) - 1.0;  // 2^53 steps over [-1, 1)
}

template <typename T>
void glorot_uniform(UniformSource& source, double fan_in, double fan_out, int64_t n, T* out) {
  const double a = std::sqrt(6.0 / (fan_in + fan_out));
  for (int64_t j = 0; j < n; ++j) out[j] = T(a * source.next());
}

template void glorot_uniform<float>(UniformSource&, double, double, int64_t, float*);
template void glorot_uniform<double>(UniformSource&, double, double, int64_t, double*);

}  // namespace gdpnet::optim
