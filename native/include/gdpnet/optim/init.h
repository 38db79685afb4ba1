// Seeded initial weights of both networks, GDPnet (model/network.h) and the MGCN
// (mgcn/mgcn.h), the same with every standard library: std::mt19937_64's output is
// fixed by the C++ standard, std's distributions are not (libstdc++ and libc++ give
// other numbers), so uniform numbers are made here from the engine's raw bits.
#pragma once

#include <cstdint>
#include <random>

namespace gdpnet::optim {

/// Uniform numbers in [-1, 1) from a seeded std::mt19937_64: 53 random bits each.
class UniformSource {
 public:
  /// The engine is seeded with seed * 0x9E3779B97F4A7C15 + 0x5EED.
  explicit UniformSource(uint64_t seed);
  double next();

 private:
  std::mt19937_64 rng_;
};

/// Glorot-uniform (Glorot & Bengio 2010): out[j] = a * u_j for j < n, with
/// a = sqrt(6 / (fan_in + fan_out)) and u_j the next numbers of `source`.
template <typename T>
void glorot_uniform(UniformSource& source, double fan_in, double fan_out, int64_t n, T* out);

}  // namespace gdpnet::optim
