// Gradient checks of every layer and loss, plus exactness tests of HSIC and Huber.
#include "gdpnet/layers/activations.h"
#include "gdpnet/layers/conv1d.h"
#include "gdpnet/layers/hsic.h"
#include "gdpnet/layers/huber.h"
#include "gdpnet/layers/linear.h"
#include "gdpnet/layers/recon_loss.h"
#include "gdpnet/layers/se_attention.h"
#include "gdpnet/layers/time_pool.h"

#include "gradcheck.h"

#include <Eigen/Dense>

using namespace gdpnet;
using namespace gdpnet::layers;
using gdpnet::testing::expect_gradient;
using gdpnet::testing::numeric_check;
using gdpnet::testing::random_vector;
using gdpnet::testing::dot;
using Vec = std::vector<double>;

// For a layer y = f(x, w), the scalar L = <y, R> with a fixed random R has dL/dy = R.
TEST(GradCheck, Conv1dInputWeightsBias) {
  for (int t_in : {16, 5, 2, 1}) {
    const Conv1dShape s{2, t_in, 3, 4};
    const size_t nin = size_t(s.batch) * t_in * s.c_in, nout = size_t(s.batch) * s.t_out() * s.c_out;
    const size_t nw = size_t(s.c_out) * 3 * s.c_in;
    Vec x = random_vector(nin, 1), w = random_vector(nw, 2), b = random_vector(s.c_out, 3);
    const Vec R = random_vector(nout, 4);
    auto loss = [&](const Vec& xx, const Vec& ww, const Vec& bb) {
      Vec col(s.col_size()), y(nout);
      conv1d_forward(s, xx.data(), ww.data(), bb.data(), col.data(), y.data());
      return dot(y, R);
    };
    Vec col(s.col_size()), y(nout), dcol(s.col_size()), dx(nin, 0.0), dw(nw, 0.0), db(s.c_out, 0.0);
    conv1d_forward(s, x.data(), w.data(), b.data(), col.data(), y.data());
    conv1d_backward(s, R.data(), col.data(), w.data(), dcol.data(), dx.data(), dw.data(), db.data());
    const std::string tag = "conv1d T_in=" + std::to_string(t_in);
    expect_gradient(tag + " dx", numeric_check([&](const Vec& v) { return loss(v, w, b); }, x, dx));
    expect_gradient(tag + " dw", numeric_check([&](const Vec& v) { return loss(x, v, b); }, w, dw));
    expect_gradient(tag + " db", numeric_check([&](const Vec& v) { return loss(x, w, v); }, b, db));
  }
}

TEST(Conv1d, MatchesDirectFormulaWithPadding) {
  const Conv1dShape s{1, 5, 2, 1};
  Vec x = random_vector(10, 7), w = random_vector(6, 8), b{0.25};
  Vec col(s.col_size()), y(3);
  conv1d_forward(s, x.data(), w.data(), b.data(), col.data(), y.data());
  for (int t = 0; t < 3; ++t) {
    double ref = b[0];
    for (int k = 0; k < 3; ++k) {
      const int ti = 2 * t - 1 + k;
      if (ti < 0 || ti >= 5) continue;
      for (int c = 0; c < 2; ++c) ref += w[size_t(k * 2 + c)] * x[size_t(ti * 2 + c)];
    }
    EXPECT_NEAR(y[size_t(t)], ref, 1e-14) << "t=" << t;
  }
}

TEST(GradCheck, Linear) {
  const int B = 3, I = 5, O = 4;
  Vec x = random_vector(B * I, 1), w = random_vector(O * I, 2), b = random_vector(O, 3);
  const Vec R = random_vector(B * O, 4);
  auto loss = [&](const Vec& xx, const Vec& ww, const Vec& bb) {
    Vec y(B * O);
    linear_forward(B, I, O, xx.data(), ww.data(), bb.data(), y.data());
    return dot(y, R);
  };
  Vec dx(B * I, 0.0), dw(O * I, 0.0), db(O, 0.0);
  linear_backward(B, I, O, R.data(), x.data(), w.data(), dx.data(), dw.data(), db.data());
  expect_gradient("linear dx", numeric_check([&](const Vec& v) { return loss(v, w, b); }, x, dx));
  expect_gradient("linear dw", numeric_check([&](const Vec& v) { return loss(x, v, b); }, w, dw));
  expect_gradient("linear db", numeric_check([&](const Vec& v) { return loss(x, w, v); }, b, db));
}

TEST(GradCheck, Activations) {
  for (Activation a : {Activation::ReLU, Activation::Tanh, Activation::Sigmoid}) {
    Vec x = random_vector(40, 11, -3, 3);
    for (auto& v : x)
      if (std::abs(v) < 1e-3) v = 0.5;  // keep finite differences off the ReLU kink
    const Vec R = random_vector(40, 12);
    auto loss = [&](const Vec& xx) {
      Vec y = xx;
      activation_forward(a, int64_t(y.size()), y.data());
      return dot(y, R);
    };
    Vec y = x, d = R;
    activation_forward(a, int64_t(y.size()), y.data());
    activation_backward(a, int64_t(y.size()), y.data(), d.data());
    expect_gradient("activation " + std::to_string(int(a)), numeric_check(loss, x, d));
  }
}

TEST(GradCheck, TimePoolIntoConcatSlice) {
  for (int f : {1, 2, 4, 8}) {
    const TimePoolShape s{2, 16, 3, f};
    const int stride = 7, off = 2;
    const size_t nin = 2 * 16 * 3, nout = size_t(2) * s.t_out() * stride;
    Vec x = random_vector(nin, 21);
    const Vec R = random_vector(nout, 22);
    auto loss = [&](const Vec& xx) {
      Vec y(nout, 0.0);
      time_pool_forward(s, xx.data(), y.data(), stride, off);
      return dot(y, R);
    };
    Vec dx(nin, 0.0);
    time_pool_backward(s, R.data(), stride, off, dx.data());
    expect_gradient("time pool f=" + std::to_string(f), numeric_check(loss, x, dx));
  }
}

TEST(TimePool, AveragesAndLeavesOtherChannels) {
  const TimePoolShape s{1, 4, 1, 2};
  const Vec x{1, 3, 5, 9};
  Vec y(2 * 3, -7.0);
  time_pool_forward(s, x.data(), y.data(), 3, 1);
  EXPECT_DOUBLE_EQ(y[1], 2.0);
  EXPECT_DOUBLE_EQ(y[4], 7.0);
  EXPECT_DOUBLE_EQ(y[0], -7.0);
  EXPECT_DOUBLE_EQ(y[2], -7.0);
}

TEST(GradCheck, SqueezeExcitation) {
  const SeShape s{3, 6, 3};
  const size_t n = 18, nh = 9;
  Vec h = random_vector(n, 31), w1 = random_vector(18, 32), b1 = random_vector(3, 33),
      w2 = random_vector(18, 34), b2 = random_vector(6, 35);
  const Vec R = random_vector(n, 36);
  auto loss = [&](const Vec& hh, const Vec& a1, const Vec& c1, const Vec& a2, const Vec& c2) {
    Vec z(nh), a(n), y(n);
    se_forward(s, hh.data(), a1.data(), c1.data(), a2.data(), c2.data(), z.data(), a.data(), y.data());
    return dot(y, R);
  };
  Vec z(nh), a(n), y(n), scratch(n + nh), dh(n, 0.0), dw1(18, 0.0), db1(3, 0.0), dw2(18, 0.0),
      db2(6, 0.0);
  se_forward(s, h.data(), w1.data(), b1.data(), w2.data(), b2.data(), z.data(), a.data(), y.data());
  se_backward(s, R.data(), h.data(), w1.data(), w2.data(), z.data(), a.data(), scratch.data(),
              dh.data(), dw1.data(), db1.data(), dw2.data(), db2.data());
  expect_gradient("se dh", numeric_check([&](const Vec& v) { return loss(v, w1, b1, w2, b2); }, h, dh));
  expect_gradient("se dw1", numeric_check([&](const Vec& v) { return loss(h, v, b1, w2, b2); }, w1, dw1));
  expect_gradient("se db1", numeric_check([&](const Vec& v) { return loss(h, w1, v, w2, b2); }, b1, db1));
  expect_gradient("se dw2", numeric_check([&](const Vec& v) { return loss(h, w1, b1, v, b2); }, w2, dw2));
  expect_gradient("se db2", numeric_check([&](const Vec& v) { return loss(h, w1, b1, w2, v); }, b2, db2));
}

TEST(GradCheck, PositionVelocityLoss) {
  const int P = 3, N = 4;
  const int64_t M = 3 * N;
  const Vec e = random_vector(size_t(2 * P * M), 41);
  const double wp = 1.0, wv = 10.0;
  auto loss = [&](const Vec& ee) {
    Vec tmp = ee;
    const ReconLoss l = recon_loss_forward_backward(P, M, N, wp, wv, tmp.data());
    return wp * l.position + wv * l.velocity;
  };
  Vec g = e;
  const ReconLoss l = recon_loss_forward_backward(P, M, N, wp, wv, g.data());
  expect_gradient("recon loss", numeric_check(loss, e, g));
  // Direct evaluation of both terms.
  double pos = 0, vel = 0;
  for (int r = 0; r < 2 * P; ++r)
    for (int64_t j = 0; j < M; ++j) pos += e[size_t(r * M + j)] * e[size_t(r * M + j)];
  for (int p = 0; p < P; ++p)
    for (int64_t j = 0; j < M; ++j) {
      const double v = e[size_t((P + p) * M + j)] - e[size_t(p * M + j)];
      vel += v * v;
    }
  EXPECT_NEAR(l.position, pos / (2 * P * N), 1e-14);
  EXPECT_NEAR(l.velocity, vel / (P * N), 1e-14);
}

TEST(GradCheck, WeightedPositionVelocityLoss) {
  const int P = 3, N = 4;
  const int64_t M = 3 * N;
  const Vec e = random_vector(size_t(2 * P * M), 43);
  std::vector<float> w(static_cast<size_t>(M), 1.0f);
  for (int64_t j = 0; j < M; ++j) w[size_t(j)] = j / 3 == 2 ? 8.0f : 1.0f;  // vertex 2 weighs 8
  const double wp = 1.0, wv = 10.0;
  auto loss = [&](const Vec& ee) {
    Vec tmp = ee;
    const ReconLoss l = recon_loss_forward_backward(P, M, N, wp, wv, tmp.data(), w.data());
    return wp * l.position + wv * l.velocity;
  };
  Vec g = e;
  const ReconLoss l = recon_loss_forward_backward(P, M, N, wp, wv, g.data(), w.data());
  expect_gradient("weighted recon loss", numeric_check(loss, e, g));
  double pos = 0, vel = 0;
  for (int r = 0; r < 2 * P; ++r)
    for (int64_t j = 0; j < M; ++j) pos += w[size_t(j)] * e[size_t(r * M + j)] * e[size_t(r * M + j)];
  for (int p = 0; p < P; ++p)
    for (int64_t j = 0; j < M; ++j) {
      const double v = e[size_t((P + p) * M + j)] - e[size_t(p * M + j)];
      vel += w[size_t(j)] * v * v;
    }
  EXPECT_NEAR(l.position, pos / (2 * P * N), 1e-13);
  EXPECT_NEAR(l.velocity, vel / (P * N), 1e-13);
  // Unit weights are the unweighted loss.
  std::vector<float> ones(static_cast<size_t>(M), 1.0f);
  Vec a = e, b = e;
  const ReconLoss lu = recon_loss_forward_backward(P, M, N, wp, wv, a.data());
  const ReconLoss lo = recon_loss_forward_backward(P, M, N, wp, wv, b.data(), ones.data());
  EXPECT_DOUBLE_EQ(lu.position, lo.position);
  EXPECT_DOUBLE_EQ(lu.velocity, lo.velocity);
  EXPECT_EQ(a, b);
}

TEST(Huber, BothBranchesAndGradient) {
  const Vec r{0.2, -0.3, 2.5, -4.0}, rhat{0.0, 0.0, 0.0, 0.0};
  // 0.5*0.04 + 0.5*0.09 + (2.5 - 0.5) + (4.0 - 0.5) over 4 elements
  EXPECT_NEAR(huber_forward_backward(2, 2, r.data(), rhat.data(), 1.0, 1.0, static_cast<double*>(nullptr)),
              (0.02 + 0.045 + 2.0 + 3.5) / 4, 1e-15);
  Vec g(4, 0.0);
  huber_forward_backward(2, 2, r.data(), rhat.data(), 1.0, 1.0, g.data());
  EXPECT_NEAR(g[0], 0.2 / 4, 1e-15);    // quadratic branch: d / n
  EXPECT_NEAR(g[2], 1.0 / 4, 1e-15);    // linear branch: xi sign(d) / n
  EXPECT_NEAR(g[3], -1.0 / 4, 1e-15);
  Vec x = random_vector(24, 51, -3, 3);
  const Vec t = random_vector(24, 52, -0.5, 0.5);
  Vec gx(24, 0.0);
  huber_forward_backward(4, 6, x.data(), t.data(), 1.0, 0.7, gx.data());
  expect_gradient("huber", numeric_check([&](const Vec& v) {
                    return 0.7 * huber_forward_backward(4, 6, v.data(), t.data(), 1.0, 1.0,
                                                        static_cast<double*>(nullptr));
                  }, x, gx));
}

TEST(Hsic, MatchesDirectTraceFormula) {
  const int m = 9, d1 = 4, d2 = 3;
  const Vec r = random_vector(m * d1, 61), rh = random_vector(m * d2, 62);
  const double s1 = 0.8, s2 = 1.3;
  // Direct: explicit kernels, H = I - 11^T/m, tr(K1 H K2 H)/(m-1)^2.
  Eigen::MatrixXd K1(m, m), K2(m, m);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j) {
      double a = 0, b = 0;
      for (int k = 0; k < d1; ++k) a += std::pow(r[size_t(i * d1 + k)] - r[size_t(j * d1 + k)], 2);
      for (int k = 0; k < d2; ++k) b += std::pow(rh[size_t(i * d2 + k)] - rh[size_t(j * d2 + k)], 2);
      K1(i, j) = std::exp(-a / (2 * s1 * s1));
      K2(i, j) = std::exp(-b / (2 * s2 * s2));
    }
  const Eigen::MatrixXd H = Eigen::MatrixXd::Identity(m, m) - Eigen::MatrixXd::Constant(m, m, 1.0 / m);
  const double direct = (K1 * H * K2 * H).trace() / double((m - 1) * (m - 1));
  const double loss = hsic_loss_forward_backward(m, d1, d2, r.data(), rh.data(), false, s1, s2, 1.0,
                                                 static_cast<double*>(nullptr));
  EXPECT_NEAR(-loss, direct, 1e-13);
  const double b = (K1 * H * K1 * H).trace() / double((m - 1) * (m - 1));
  const double c = (K2 * H * K2 * H).trace() / double((m - 1) * (m - 1));
  const double nloss = hsic_loss_forward_backward(m, d1, d2, r.data(), rh.data(), true, s1, s2, 1.0,
                                                  static_cast<double*>(nullptr));
  EXPECT_NEAR(nloss, 1.0 - direct / std::sqrt(b * c), 1e-12);
  // hsic_value on kernels built by gaussian_kernel agrees too.
  Vec k1(m * m), k2(m * m);
  gaussian_kernel(m, d1, r.data(), s1, k1.data());
  gaussian_kernel(m, d2, rh.data(), s2, k2.data());
  EXPECT_NEAR(hsic_value(m, k1.data(), k2.data()), direct, 1e-13);
}

TEST(Hsic, MedianBandwidthIsMedianDistance) {
  // Points on a line at 0, 1, 3: distances 1, 2, 3 -> median 2.
  const Vec x{0, 1, 3};
  EXPECT_DOUBLE_EQ(median_bandwidth(3, 1, x.data()), 2.0);
  const Vec same{1, 1, 1, 1};
  EXPECT_GT(median_bandwidth(2, 2, same.data()), 0.0);
}

TEST(Hsic, DependentBeatsIndependent) {
  const int m = 64, d = 5;
  const Vec r = random_vector(m * d, 71);
  Vec dep = r;  // a smooth function of r
  for (auto& v : dep) v = std::sin(2 * v);
  const Vec ind = random_vector(m * d, 72);
  const double hd = -hsic_loss_forward_backward(m, d, d, r.data(), dep.data(), false, 0, 0, 1,
                                                static_cast<double*>(nullptr));
  const double hi = -hsic_loss_forward_backward(m, d, d, r.data(), ind.data(), false, 0, 0, 1,
                                                static_cast<double*>(nullptr));
  EXPECT_GT(hd, 3 * hi);
}

TEST(GradCheck, HsicPlainAndNormalised) {
  const int m = 8, d1 = 5, d2 = 3;
  const Vec r = random_vector(m * d1, 81), rh = random_vector(m * d2, 82);
  const double s1 = median_bandwidth(m, d1, r.data()), s2 = median_bandwidth(m, d2, rh.data());
  for (bool normalized : {false, true}) {
    Vec g(r.size(), 0.0);
    hsic_loss_forward_backward(m, d1, d2, r.data(), rh.data(), normalized, s1, s2, 0.3, g.data());
    expect_gradient(normalized ? "normalised hsic" : "hsic",
                    numeric_check([&](const Vec& v) {
                      return 0.3 * hsic_loss_forward_backward(m, d1, d2, v.data(), rh.data(),
                                                              normalized, s1, s2, 1.0,
                                                              static_cast<double*>(nullptr));
                    }, r, g));
  }
}
