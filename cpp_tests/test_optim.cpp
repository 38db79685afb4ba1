// Tests of the optimiser and initialiser both networks use (gdpnet/optim): Adam against
// its formula in double, independence from the thread count, the eps floor; the
// portable uniform numbers and the Glorot bound.
#include "gdpnet/optim/adam.h"
#include "gdpnet/optim/init.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

using namespace gdpnet;
using namespace gdpnet::optim;

namespace {

/// n gradients of mixed signs and magnitudes, a function of (i, step).
std::vector<float> gradients(size_t n, int step) {
  std::vector<float> g(n);
  for (size_t i = 0; i < n; ++i) g[i] = float(std::sin(0.37 * double(i) + step) * std::pow(10.0, double(i % 7) - 4));
  return g;
}

}  // namespace

TEST(Adam, FollowsItsFormula) {
  const size_t n = 1000;
  const AdamConfig c{1e-3f, 0.9f, 0.999f, 1e-8f};
  Adam adam(n);
  std::vector<float> p(n, 0.5f);
  std::vector<double> pd(n, 0.5), md(n, 0.0), vd(n, 0.0);
  for (int t = 1; t <= 5; ++t) {
    const std::vector<float> g = gradients(n, t);
    adam.update(c, t, p.data(), g.data());
    const double c1 = 1.0 / (1.0 - std::pow(double(c.beta1), t)), c2 = 1.0 / (1.0 - std::pow(double(c.beta2), t));
    for (size_t i = 0; i < n; ++i) {
      md[i] = c.beta1 * md[i] + (1.0 - c.beta1) * g[i];
      vd[i] = c.beta2 * vd[i] + (1.0 - c.beta2) * double(g[i]) * g[i];
      pd[i] -= c.learning_rate * (md[i] * c1) / (std::sqrt(vd[i] * c2) + c.eps);
    }
  }
  for (size_t i = 0; i < n; ++i) {
    EXPECT_NEAR(p[i], pd[i], 1e-6) << i;
    const double g_scale = std::pow(10.0, double(i % 7) - 4);  // of gradient i (see gradients())
    EXPECT_NEAR(adam.first_moment()[i], md[i], 1e-6 * g_scale) << i;
    EXPECT_NEAR(adam.second_moment()[i], vd[i], 1e-6 * g_scale * g_scale) << i;
  }
  adam.reset();
  for (size_t i = 0; i < n; ++i) EXPECT_EQ(adam.first_moment()[i] + adam.second_moment()[i], 0.f);
}

TEST(Adam, SameBitsForEveryThreadCount) {
  const size_t n = 200000;  // 13 blocks: the parallel loop runs
  const AdamConfig c{3e-3f, 0.9f, 0.999f, 1e-8f};
  std::vector<std::vector<float>> results;
  for (int threads : {1, 2, 3}) {
    Adam adam(n);
    std::vector<float> p(n, 0.f);
    for (int t = 1; t <= 3; ++t) adam.update(c, t, p.data(), gradients(n, t).data(), threads);
    results.push_back(p);
  }
  EXPECT_EQ(results[0], results[1]);
  EXPECT_EQ(results[0], results[2]);
}

TEST(Adam, ScaledEpsKeepsAFloor) {
  EXPECT_EQ(scaled_eps(1e-8f, 1e-6), float(1e-8 * 1e-6));
  EXPECT_EQ(scaled_eps(1e-8f, 1e-40), std::numeric_limits<float>::min());
  EXPECT_EQ(scaled_eps(0.f, 1.0), std::numeric_limits<float>::min());
}

TEST(Init, UniformNumbersComeFromTheEnginesRawBits) {
  // std::mt19937_64's output is fixed by the C++ standard: the same numbers everywhere.
  std::mt19937_64 rng(7 * 0x9E3779B97F4A7C15ull + 0x5EEDull);
  UniformSource u(7);
  double lo = 1, hi = -1, sum = 0;
  for (int i = 0; i < 10000; ++i) {
    const double x = u.next();
    EXPECT_EQ(x, double(rng() >> 11) / 4503599627370496.0 - 1.0) << i;  // 53 bits over [-1, 1)
    lo = std::min(lo, x);
    hi = std::max(hi, x);
    sum += x;
  }
  EXPECT_GE(lo, -1.0);
  EXPECT_LT(hi, 1.0);
  EXPECT_LT(lo, -0.99);
  EXPECT_GT(hi, 0.99);
  EXPECT_NEAR(sum / 10000, 0.0, 0.03);
  UniformSource a(3), b(3), other(4);
  const double first = a.next();
  EXPECT_EQ(first, b.next());
  EXPECT_NE(first, other.next());
}

TEST(Init, GlorotUniformStaysWithinItsBound) {
  UniformSource u(1);
  std::vector<float> w(4000);
  glorot_uniform(u, 30.0, 20.0, int64_t(w.size()), w.data());
  const float a = float(std::sqrt(6.0 / 50.0));
  float lo = 0, hi = 0;
  for (float x : w) {
    EXPECT_LE(std::abs(x), a);
    lo = std::min(lo, x);
    hi = std::max(hi, x);
  }
  EXPECT_LT(lo, -0.95f * a);
  EXPECT_GT(hi, 0.95f * a);
  // The same source gives the same numbers in double (the precision of the checks).
  UniformSource uf(9), ud(9);
  std::vector<float> f(10);
  std::vector<double> d(10);
  glorot_uniform(uf, 4.0, 2.0, 10, f.data());
  glorot_uniform(ud, 4.0, 2.0, 10, d.data());
  for (int i = 0; i < 10; ++i) EXPECT_EQ(f[size_t(i)], float(d[size_t(i)]));
}
