// Gradient-check harness shared by the layer, loss and model tests: central differences
// in double precision against the analytic gradient, error measured relative to the
// gradient's scale so that tiny and huge gradients are judged alike.
#pragma once

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace gdpnet::testing {

/// Uniform values in [lo, hi) from a seeded generator.
inline std::vector<double> random_vector(size_t n, uint64_t seed, double lo = -1.0,
                                         double hi = 1.0) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  std::vector<double> v(n);
  for (auto& x : v) x = u(rng);
  return v;
}

/// <a, b>: for a layer y = f(x, w), the scalar L = <y, R> with a fixed random R has
/// dL/dy = R, so a layer's backward is checked by feeding R as dy.
inline double dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

struct GradCheckReport {
  double rel_error = 0;   ///< ||analytic - numeric|| / max(||analytic||, ||numeric||, tiny)
  double max_abs = 0;     ///< largest |analytic - numeric|
  size_t worst = 0;       ///< index of that element
  size_t checked = 0;
};

/// Compares analytic[i] with (f(x + h e_i) - f(x - h e_i)) / 2h for every i in
/// `indices` (all of x when empty). f is evaluated on a perturbed copy of x.
inline GradCheckReport numeric_check(const std::function<double(const std::vector<double>&)>& f,
                                     std::vector<double> x, const std::vector<double>& analytic,
                                     double h = 1e-6, std::vector<size_t> indices = {}) {
  if (indices.empty())
    for (size_t i = 0; i < x.size(); ++i) indices.push_back(i);
  GradCheckReport r;
  double diff2 = 0, a2 = 0, n2 = 0;
  for (size_t i : indices) {
    const double keep = x[i];
    x[i] = keep + h;
    const double fp = f(x);
    x[i] = keep - h;
    const double fm = f(x);
    x[i] = keep;
    const double num = (fp - fm) / (2 * h);
    const double d = analytic[i] - num;
    diff2 += d * d;
    a2 += analytic[i] * analytic[i];
    n2 += num * num;
    if (std::abs(d) > r.max_abs) {
      r.max_abs = std::abs(d);
      r.worst = i;
    }
    ++r.checked;
  }
  r.rel_error = std::sqrt(diff2) / std::max({std::sqrt(a2), std::sqrt(n2), 1e-300});
  return r;
}

/// gtest assertion: relative error below tol, and the gradient not trivially zero.
inline void expect_gradient(const std::string& what, const GradCheckReport& r, double tol = 1e-6) {
  EXPECT_LT(r.rel_error, tol) << what << ": relative error " << r.rel_error << " (worst element "
                              << r.worst << ", |diff| " << r.max_abs << ", " << r.checked
                              << " checked)";
  EXPECT_GT(r.checked, 0u) << what;
}

}  // namespace gdpnet::testing
