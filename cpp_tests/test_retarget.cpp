// Tests of the retargeting core: mouth landmarks and measures on the demo head driven by
// the mouth rig (responses, linearity, mirror symmetry, scale, a closed mouth, refused
// input), and the bounded least-squares weight solver (KKT conditions, a slow reference
// solver, independent frames, bounds, exact recovery, zero keys, measure weights, the
// objective, progress and cancel, refused input).
#include "gdpnet/retarget/mouth_measures.h"
#include "gdpnet/retarget/solver.h"
#include "gdpnet/synth/demo_head.h"
#include "gdpnet/synth/mouth_rig.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <vector>

using namespace gdpnet;
using namespace gdpnet::retarget;

namespace {

const mesh::DemoHead& head() {
  static const mesh::DemoHead h = mesh::make_demo_head();
  return h;
}

const rig::MouthRig& demo_rig() {
  static const rig::MouthRig r(head().mesh.V, head().mouth_loop);
  return r;
}

articulation::Target channel(articulation::Channel c, float v = 1.f) {
  articulation::Target a{};
  a[size_t(c)] = v;
  return a;
}

/// Measures (kMeasures) of one displacement field.
Eigen::VectorXf measures_of(const MouthLandmarks& lm, const MatR<float>& d) {
  return measure(lm, d.data(), 1, d.rows()).row(0).transpose();
}

Eigen::VectorXf rig_measures(const MouthLandmarks& lm, const articulation::Target& a) {
  return measures_of(lm, demo_rig().displacement(a));
}

/// For each vertex of the demo head, the index of its mirror image (x -> -x): the nearest
/// vertex to the mirrored position (the head is symmetric to 0.03 mm).
std::vector<int32_t> mirror_map(const MatR<float>& V) {
  std::vector<int32_t> m(size_t(V.rows()));
  for (int64_t i = 0; i < V.rows(); ++i) {
    const Eigen::RowVector3f p(-V(i, 0), V(i, 1), V(i, 2));
    Eigen::Index best = 0;
    (V.rowwise() - p).rowwise().squaredNorm().minCoeff(&best);
    m[size_t(i)] = int32_t(best);
  }
  return m;
}

}  // namespace

// ---- landmarks and measures ------------------------------------------------------------

TEST(RetargetMeasures, NamesInOrder) {
  EXPECT_STREQ(measure_name(kLipGap), "lip_gap");
  EXPECT_STREQ(measure_name(kMouthWidth), "mouth_width");
  EXPECT_STREQ(measure_name(kCornerAsymmetry), "corner_asymmetry");
  EXPECT_STREQ(measure_name(kMouthShift), "mouth_shift");
  EXPECT_THROW(measure_name(kMeasures), InvalidArgument);
  EXPECT_THROW(measure_name(-1), InvalidArgument);
}

TEST(RetargetMeasures, DemoHeadLandmarks) {
  const MatR<float>& V = head().mesh.V;
  const MouthLandmarks lm = mouth_landmarks(V, head().mouth_loop);
  double xmin = 1e9, xmax = -1e9;
  for (int32_t i : head().mouth_loop) {
    xmin = std::min(xmin, double(V(i, 0)));
    xmax = std::max(xmax, double(V(i, 0)));
  }
  EXPECT_NEAR(lm.width, xmax - xmin, 1e-9);
  ASSERT_FALSE(lm.upper.empty());
  ASSERT_FALSE(lm.lower.empty());
  // every upper-lip vertex is above every lower-lip vertex (an open mouth)
  float upper_min = 1e9f, lower_max = -1e9f;
  for (int32_t i : lm.upper) upper_min = std::min(upper_min, V(i, 1));
  for (int32_t i : lm.lower) lower_max = std::max(lower_max, V(i, 1));
  EXPECT_GT(upper_min, lower_max);
  for (int32_t i : lm.left_corner) EXPECT_GT(V(i, 0), lm.centre.x() + 0.35 * lm.width);
  for (int32_t i : lm.right_corner) EXPECT_LT(V(i, 0), lm.centre.x() - 0.35 * lm.width);
  ASSERT_FALSE(lm.chin.empty());
  const std::set<int32_t> lips(head().lip_vertices.begin(), head().lip_vertices.end());
  for (int32_t i : lm.chin) {
    EXPECT_LT(V(i, 1), lm.centre.y() - 0.29 * lm.width);
    EXPECT_GT(V(i, 1), lm.centre.y() - 1.21 * lm.width);
    EXPECT_GT(V(i, 2), lm.centre.z() - lm.width) << "chin vertex " << i << " is not on the front";
  }
  // Teeth behind the chin (copies of the chin region pushed back) are not the chin.
  MatR<float> with_teeth(V.rows() + int64_t(lm.chin.size()), 3);
  with_teeth.topRows(V.rows()) = V;
  for (size_t j = 0; j < lm.chin.size(); ++j) {
    with_teeth.row(V.rows() + int64_t(j)) = V.row(lm.chin[j]);
    with_teeth(V.rows() + int64_t(j), 2) -= float(0.3 * lm.width);
  }
  const MouthLandmarks lt = mouth_landmarks(with_teeth, head().mouth_loop);
  EXPECT_EQ(lt.chin, lm.chin);
  for (const auto* w : {&lm.upper_weights, &lm.lower_weights, &lm.left_weights, &lm.right_weights, &lm.chin_weights}) {
    double s = 0;
    for (double x : *w) {
      EXPECT_GT(x, 0);
      s += x;
    }
    EXPECT_NEAR(s, 1.0, 1e-12);
  }
}

TEST(RetargetMeasures, RigChannelsMoveTheirMeasures) {
  const MouthLandmarks lm = mouth_landmarks(head().mesh.V, head().mouth_loop);
  const Eigen::VectorXf rest = measures_of(lm, MatR<float>::Zero(head().mesh.V.rows(), 3));
  EXPECT_EQ(rest.cwiseAbs().maxCoeff(), 0.f);
  const Eigen::VectorXf jaw = rig_measures(lm, channel(articulation::kJaw));
  // the rig opens the lips by 15 mm at jaw = 1; the mouth is 47 mm wide
  EXPECT_NEAR(jaw(kLipGap), 0.015 / lm.width, 0.1 * 0.015 / lm.width);
  EXPECT_GT(jaw(kJawDrop), 0.1);
  EXPECT_GT(jaw(kLowerLipDrop), 0.1);
  EXPECT_GT(jaw(kLowerLipDrop), 3 * std::abs(jaw(kUpperLipRaise)));
  EXPECT_NEAR(jaw(kCornerAsymmetry), 0.f, 1e-3f);  // a symmetric motion (the head: to 0.03 mm)
  EXPECT_NEAR(jaw(kMouthShift), 0.f, 1e-3f);
  const Eigen::VectorXf spread = rig_measures(lm, channel(articulation::kSpread));
  EXPECT_GT(spread(kMouthWidth), 0.1);
  const Eigen::VectorXf round = rig_measures(lm, channel(articulation::kRound));
  EXPECT_LT(round(kMouthWidth), -0.2);
  const Eigen::VectorXf protrude = rig_measures(lm, channel(articulation::kProtrude));
  EXPECT_GT(protrude(kProtrusion), 0.1);
  EXPECT_LT(std::abs(protrude(kLipGap)), 0.2 * protrude(kProtrusion));
  const Eigen::VectorXf close = rig_measures(lm, channel(articulation::kClose));
  EXPECT_LT(close(kLipGap), 0.f);
}

TEST(RetargetMeasures, LinearInTheDisplacement) {
  const MouthLandmarks lm = mouth_landmarks(head().mesh.V, head().mouth_loop);
  const MatR<float> a = demo_rig().displacement(channel(articulation::kJaw));
  const MatR<float> b = demo_rig().displacement(channel(articulation::kSpread));
  const MatR<float> c = demo_rig().displacement(channel(articulation::kProtrude));
  const float wa = 0.7f, wb = -0.4f, wc = 1.3f;
  const MatR<float> sum = wa * a + wb * b + wc * c;
  const Eigen::VectorXf direct = measures_of(lm, sum);
  const Eigen::VectorXf combined = wa * measures_of(lm, a) + wb * measures_of(lm, b) + wc * measures_of(lm, c);
  EXPECT_LT((direct - combined).cwiseAbs().maxCoeff(), 1e-6f * (1 + direct.cwiseAbs().maxCoeff()));
  // several frames at once equal frame by frame
  MatR<float> frames(3, a.size());
  frames.row(0) = Eigen::Map<const Eigen::RowVectorXf>(a.data(), a.size());
  frames.row(1) = Eigen::Map<const Eigen::RowVectorXf>(b.data(), b.size());
  frames.row(2) = Eigen::Map<const Eigen::RowVectorXf>(sum.data(), sum.size());
  const MatR<float> all = measure(lm, frames.data(), 3, a.rows());
  EXPECT_EQ((all.row(0).transpose() - measures_of(lm, a)).cwiseAbs().maxCoeff(), 0.f);
  EXPECT_EQ((all.row(2).transpose() - direct).cwiseAbs().maxCoeff(), 0.f);
}

TEST(RetargetMeasures, MirroredDisplacementFlipsTheSides) {
  const MatR<float>& V = head().mesh.V;
  const MouthLandmarks lm = mouth_landmarks(V, head().mouth_loop);
  const std::vector<int32_t> mirror = mirror_map(V);
  for (int32_t i : head().lip_vertices)
    ASSERT_LT((V.row(mirror[size_t(i)]) - Eigen::RowVector3f(-V(i, 0), V(i, 1), V(i, 2))).norm(), 1e-4f)
        << "the demo head is not symmetric at vertex " << i;
  // A lopsided field: the left side of the mouth raised and pushed out, the jaw opened.
  MatR<float> d = demo_rig().displacement(channel(articulation::kJaw, 0.4f));
  for (int64_t i = 0; i < V.rows(); ++i) {
    const double x = (V(i, 0) - lm.centre.x()) / lm.width, y = (V(i, 1) - lm.centre.y()) / lm.width;
    const double bump = std::exp(-(std::pow(x - 0.5, 2) + y * y) / 0.02);
    d(i, 1) += float(0.002 * bump);
    d(i, 0) += float(0.001 * bump);
  }
  MatR<float> mirrored(d.rows(), 3);
  for (int64_t i = 0; i < V.rows(); ++i) {
    const int32_t j = mirror[size_t(i)];
    mirrored(i, 0) = -d(j, 0);
    mirrored(i, 1) = d(j, 1);
    mirrored(i, 2) = d(j, 2);
  }
  const Eigen::VectorXf m = measures_of(lm, d), mm = measures_of(lm, mirrored);
  EXPECT_GT(m(kCornerAsymmetry), 0.01) << "the left corner went up";
  EXPECT_GT(m(kMouthShift), 0.005) << "the mouth moved to the left";
  // (up to the head's own asymmetry, about 1e-4)
  EXPECT_NEAR(mm(kCornerAsymmetry), -m(kCornerAsymmetry), 1e-2 * std::abs(m(kCornerAsymmetry)) + 3e-4);
  EXPECT_NEAR(mm(kMouthShift), -m(kMouthShift), 1e-2 * std::abs(m(kMouthShift)) + 3e-4);
  for (int k : {kLipGap, kMouthWidth, kProtrusion, kJawDrop, kUpperLipRaise, kLowerLipDrop, kCornerHeight})
    EXPECT_NEAR(mm(k), m(k), 1e-2 * std::abs(m(k)) + 3e-4) << measure_name(k);
}

TEST(RetargetMeasures, ScaleAndTranslationFree) {
  const MatR<float>& V = head().mesh.V;
  const MouthLandmarks lm = mouth_landmarks(V, head().mouth_loop);
  const MatR<float> d = demo_rig().displacement(channel(articulation::kJaw)) +
                        demo_rig().displacement(channel(articulation::kSpread, 0.5f));
  const Eigen::VectorXf m = measures_of(lm, d);
  for (float s : {100.f, 0.37f}) {  // metres to centimetres, and an odd factor
    MatR<float> Vs = s * V;
    Vs.rowwise() += Eigen::RowVector3f(0.5f, -1.f, 2.f) * s;
    const MouthLandmarks ls = mouth_landmarks(Vs, head().mouth_loop);
    EXPECT_EQ(ls.upper, lm.upper);
    EXPECT_EQ(ls.lower, lm.lower);
    EXPECT_EQ(ls.chin, lm.chin);
    EXPECT_NEAR(ls.width, s * lm.width, 1e-5 * s * lm.width);
    const MatR<float> ds = s * d;
    const Eigen::VectorXf ms = measures_of(ls, ds);
    EXPECT_LT((ms - m).cwiseAbs().maxCoeff(), 1e-4f * (1 + m.cwiseAbs().maxCoeff())) << "scale " << s;
  }
}

TEST(RetargetMeasures, ClosedMouthFromAPaintedBand) {
  const MatR<float>& V0 = head().mesh.V;
  const std::vector<int32_t>& loop = head().mouth_loop;
  // Close the mouth: each upper-lip loop vertex and the lower one below it meet half way.
  MatR<float> V = V0;
  const size_t half = loop.size() / 2;  // upper edge right to left, then the lower edge back
  for (size_t j = 0; j < half; ++j) {
    const int32_t u = loop[j], l = loop[loop.size() - 1 - j];
    const float mid = 0.5f * (V0(u, 1) + V0(l, 1));
    V(u, 1) = V(l, 1) = mid;
  }
  float seam = 0;
  for (int32_t i : loop) seam += V(i, 1) / float(loop.size());
  const MouthLandmarks lm = mouth_landmarks(V, head().lip_vertices);
  ASSERT_FALSE(lm.upper.empty());
  ASSERT_FALSE(lm.lower.empty());
  const float mm = 0.001f;
  for (int32_t i : lm.upper) EXPECT_GT(V(i, 1), seam - 0.5f * mm) << "upper-lip vertex " << i << " is below the seam";
  for (int32_t i : lm.lower) EXPECT_LT(V(i, 1), seam + 0.5f * mm) << "lower-lip vertex " << i << " is above the seam";
  int above = 0, below = 0;
  for (int32_t i : lm.upper) above += V(i, 1) > seam + mm;
  for (int32_t i : lm.lower) below += V(i, 1) < seam - mm;
  EXPECT_GT(above, 3);
  EXPECT_GT(below, 3);
  // The rig's motions (built on the open head) read the same way on the closed one.
  const MouthLandmarks open = mouth_landmarks(V0, loop);
  for (auto c : {articulation::kJaw, articulation::kSpread, articulation::kRound, articulation::kProtrude}) {
    const Eigen::VectorXf a = rig_measures(open, channel(c)), b = rig_measures(lm, channel(c));
    for (int k = 0; k < kMeasures; ++k)
      if (std::abs(a(k)) > 0.05) {
        EXPECT_GT(a(k) * b(k), 0) << measure_name(k) << " of channel " << int(c);
        EXPECT_GT(std::abs(b(k)), 0.3 * std::abs(a(k))) << measure_name(k) << " of channel " << int(c);
      }
  }
  const Eigen::VectorXf jaw = rig_measures(lm, channel(articulation::kJaw));
  EXPECT_GT(jaw(kLipGap), 0.1);
  EXPECT_GT(jaw(kJawDrop), 0.1);
}

TEST(RetargetMeasures, RefusesBadInput) {
  const MatR<float>& V = head().mesh.V;
  const std::vector<int32_t>& loop = head().mouth_loop;
  EXPECT_THROW(mouth_landmarks(V, std::vector<int32_t>(loop.begin(), loop.begin() + 5)), InvalidArgument);
  std::vector<int32_t> bad = loop;
  bad[3] = int32_t(V.rows());
  EXPECT_THROW(mouth_landmarks(V, bad), InvalidArgument);
  bad[3] = -1;
  EXPECT_THROW(mouth_landmarks(V, bad), InvalidArgument);
  // no width: six vertices on one vertical line
  MatR<float> W = V;
  for (int i = 0; i < 6; ++i) W(loop[size_t(i)], 0) = 0.f;
  EXPECT_THROW(mouth_landmarks(W, std::vector<int32_t>(loop.begin(), loop.begin() + 6)), InvalidArgument);
  // no vertex on one side: a flat lip line
  MatR<float> F = V;
  for (int32_t i : loop) F(i, 1) = -0.05f;
  EXPECT_THROW(mouth_landmarks(F, loop), InvalidArgument);
  // no chin: a mesh of the lips alone
  MatR<float> lips_only(loop.size(), 3);
  std::vector<int32_t> idx;
  for (size_t j = 0; j < loop.size(); ++j) {
    lips_only.row(int64_t(j)) = V.row(loop[j]);
    idx.push_back(int32_t(j));
  }
  EXPECT_THROW(mouth_landmarks(lips_only, idx), InvalidArgument);
  MatR<float> nan = V;
  nan(17, 2) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(mouth_landmarks(nan, loop), InvalidArgument);
  LandmarkConfig cfg;
  cfg.chin_bottom = 0.1;
  EXPECT_THROW(mouth_landmarks(V, loop, cfg), InvalidArgument);

  const MouthLandmarks lm = mouth_landmarks(V, loop);
  MatR<float> d = MatR<float>::Zero(V.rows(), 3);
  EXPECT_THROW(measure(lm, d.data(), 1, 100), InvalidArgument);  // landmarks of another mesh
  d(lm.upper[0], 1) = std::numeric_limits<float>::infinity();
  EXPECT_THROW(measure(lm, d.data(), 1, V.rows()), InvalidArgument);
  EXPECT_THROW(measure(MouthLandmarks{}, d.data(), 1, V.rows()), InvalidArgument);
}

// ---- the solver ------------------------------------------------------------------------

namespace {

struct Problem {
  MatR<double> A;  // M x K
  MatR<float> B;   // T x M
};

/// Correlated effects (keys are noisy mixtures of a few base motions) and targets that
/// are smooth in time, partly out of reach.
Problem random_problem(int T, int M, int K, unsigned seed, double reach = 1.3) {
  std::mt19937 gen(seed);
  std::normal_distribution<double> n01;
  const int bases = std::max(2, M - 1);
  MatR<double> base(M, bases);
  for (int i = 0; i < base.size(); ++i) base.data()[i] = 0.2 * n01(gen);
  MatR<double> mix(bases, K);
  for (int i = 0; i < mix.size(); ++i) mix.data()[i] = std::abs(n01(gen));
  Problem p;
  p.A = base * mix / double(bases);
  for (int i = 0; i < p.A.size(); ++i) p.A.data()[i] += 0.02 * n01(gen);
  // smooth weights in [0, reach], through the effects, plus a little noise
  MatR<double> W(T, K);
  std::vector<double> phase(static_cast<size_t>(K)), speed(static_cast<size_t>(K));
  for (int k = 0; k < K; ++k) {
    phase[size_t(k)] = 6.28 * std::uniform_real_distribution<double>()(gen);
    speed[size_t(k)] = 0.05 + 0.2 * std::uniform_real_distribution<double>()(gen);
  }
  for (int t = 0; t < T; ++t)
    for (int k = 0; k < K; ++k)
      W(t, k) = std::max(0.0, reach * 0.5 * (1 + std::sin(speed[size_t(k)] * t + phase[size_t(k)])) - 0.2);
  p.B = (W * p.A.transpose()).cast<float>();
  for (int i = 0; i < p.B.size(); ++i) p.B.data()[i] += float(0.005 * n01(gen));
  return p;
}

/// The objective's gradient (T x K) at W.
MatR<double> gradient(const Problem& p, const MatR<double>& W, const SolveConfig& cfg) {
  const int64_t T = W.rows();
  VecX<double> omega = VecX<double>::Ones(p.A.rows());
  if (!cfg.measure_weights.empty()) omega = CMapV<double>(cfg.measure_weights.data(), p.A.rows());
  const MatR<double> R = W * p.A.transpose() - p.B.cast<double>();
  MatR<double> G = 2 * (R * omega.asDiagonal()) * p.A + 2 * cfg.ridge * W;
  if (!cfg.frame_weights.empty()) G = CMapV<double>(cfg.frame_weights.data(), T).asDiagonal() * G;
  for (int64_t t = 0; t < T; ++t) {
    if (t > 0) G.row(t) += 2 * cfg.smoothness * (W.row(t) - W.row(t - 1));
    if (t + 1 < T) G.row(t) += 2 * cfg.smoothness * (W.row(t) - W.row(t + 1));
  }
  return G;
}

/// Largest violation of the KKT conditions of the box: |g| where 0 < w < 1, max(0, -g)
/// at w = 0, max(0, g) at w = 1.
double kkt_violation(const Problem& p, const MatR<double>& W, const SolveConfig& cfg) {
  const MatR<double> G = gradient(p, W, cfg);
  double worst = 0;
  for (int64_t i = 0; i < W.size(); ++i) {
    const double w = W.data()[i], g = G.data()[i];
    worst = std::max(worst, w <= 0 ? std::max(0.0, -g) : w >= 1 ? std::max(0.0, g) : std::abs(g));
  }
  return worst;
}

/// The slow reference: projected gradient descent with step 1 / L, run to convergence.
MatR<double> reference_solve(const Problem& p, const SolveConfig& cfg, int iterations = 200000) {
  const int64_t T = p.B.rows(), K = p.A.cols();
  VecX<double> omega = VecX<double>::Ones(p.A.rows());
  if (!cfg.measure_weights.empty()) omega = CMapV<double>(cfg.measure_weights.data(), p.A.rows());
  const Eigen::MatrixXd H = 2 * p.A.transpose() * omega.asDiagonal() * p.A;
  const double L = H.eigenvalues().real().maxCoeff() + 2 * cfg.ridge + 8 * cfg.smoothness;
  MatR<double> W = MatR<double>::Zero(T, K);
  for (int it = 0; it < iterations; ++it) {
    const MatR<double> next = (W - gradient(p, W, cfg) / L).cwiseMax(0.0).cwiseMin(1.0);
    const double change = (next - W).cwiseAbs().maxCoeff();
    W = next;
    if (change < 1e-13) break;
  }
  return W;
}

SolveConfig tight(double smoothness, double ridge) {
  SolveConfig cfg;
  cfg.smoothness = smoothness;
  cfg.ridge = ridge;
  cfg.tolerance = 1e-11;
  cfg.max_sweeps = 5000;
  return cfg;
}

}  // namespace

TEST(RetargetSolver, KktConditionsOnRandomProblems) {
  for (unsigned seed = 0; seed < 6; ++seed) {
    const Problem p = random_problem(90 + 37 * int(seed), 5 + int(seed % 3), 12 + 3 * int(seed), seed);
    for (const auto& [lambda, mu] : std::vector<std::pair<double, double>>{{0.0, 1e-3}, {0.01, 1e-4}, {0.2, 1e-3}}) {
      const SolveConfig cfg = tight(lambda, mu);
      const SolveResult r = solve_weights(p.A, p.B, cfg);
      ASSERT_TRUE(r.converged) << "seed " << seed << " lambda " << lambda;
      EXPECT_GE(r.weights.minCoeff(), 0.f);
      EXPECT_LE(r.weights.maxCoeff(), 1.f);
      const double scale = gradient(p, MatR<double>::Zero(p.B.rows(), p.A.cols()), cfg).cwiseAbs().maxCoeff();
      // float weights: the gradient is exact up to their rounding
      EXPECT_LT(kkt_violation(p, r.weights.cast<double>(), cfg), 1e-5 * scale)
          << "seed " << seed << " lambda " << lambda;
      EXPECT_NEAR(r.objective, objective(p.A, p.B, r.weights, cfg), 1e-12 * (1 + r.objective));
    }
  }
}

TEST(RetargetSolver, MatchesASlowReferenceSolver) {
  for (unsigned seed = 10; seed < 13; ++seed) {
    const Problem p = random_problem(40, 4, 7, seed);
    const SolveConfig cfg = tight(0.05, 2e-3);
    const SolveResult r = solve_weights(p.A, p.B, cfg);
    const MatR<double> ref = reference_solve(p, cfg);
    EXPECT_LT((r.weights.cast<double>() - ref).cwiseAbs().maxCoeff(), 1e-5) << "seed " << seed;
    const double f_ref = objective(p.A, p.B, ref.cast<float>(), cfg);
    EXPECT_LE(r.objective, f_ref * (1 + 1e-6)) << "seed " << seed;
  }
}

TEST(RetargetSolver, AccelerationAndCoarseGridsReachTheSameOptimum) {
  const Problem p = random_problem(700, 9, 30, 21);
  SolveConfig cfg = tight(0.05, 1e-3);
  cfg.tolerance = 1e-9;
  const SolveResult full = solve_weights(p.A, p.B, cfg);
  SolveConfig plain = cfg;
  plain.acceleration_memory = 0;
  plain.multilevel = false;
  plain.max_sweeps = 100000;
  const SolveResult slow = solve_weights(p.A, p.B, plain);
  ASSERT_TRUE(full.converged);
  ASSERT_TRUE(slow.converged);
  EXPECT_GT(full.coarse_sweeps, 0);
  EXPECT_EQ(slow.coarse_sweeps, 0);
  EXPECT_LT(full.sweeps, slow.sweeps);
  EXPECT_LT((full.weights - slow.weights).cwiseAbs().maxCoeff(), 1e-4f);
  EXPECT_NEAR(full.objective, slow.objective, 1e-7 * slow.objective);
}

TEST(RetargetSolver, NoSmoothnessSolvesEveryFrameOnItsOwn) {
  const Problem p = random_problem(25, 6, 14, 3);
  const SolveConfig cfg = tight(0.0, 1e-3);
  const SolveResult all = solve_weights(p.A, p.B, cfg);
  for (int64_t t = 0; t < p.B.rows(); ++t) {
    const MatR<float> one = p.B.row(t);
    const SolveResult r = solve_weights(p.A, one, cfg);
    EXPECT_LT((r.weights.row(0) - all.weights.row(t)).cwiseAbs().maxCoeff(), 1e-6f) << "frame " << t;
  }
}

TEST(RetargetSolver, RespectsTheBounds) {
  Problem p = random_problem(50, 5, 9, 4);
  p.B *= 10.f;  // far out of reach both ways
  p.B.bottomRows(25) *= -1.f;
  const SolveResult r = solve_weights(p.A, p.B, tight(0.01, 1e-4));
  EXPECT_GE(r.weights.minCoeff(), 0.f);
  EXPECT_LE(r.weights.maxCoeff(), 1.f);
  EXPECT_EQ(r.weights.maxCoeff(), 1.f);
  EXPECT_EQ(r.weights.minCoeff(), 0.f);
}

TEST(RetargetSolver, RecoversAFeasibleExactTarget) {
  // K <= M with independent columns: the weights are identifiable.
  const Problem p = random_problem(60, 9, 6, 5);
  MatR<double> truth(60, 6);
  for (int t = 0; t < 60; ++t)
    for (int k = 0; k < 6; ++k) truth(t, k) = 0.5 + 0.4 * std::sin(0.1 * t + k);
  const MatR<float> B = (truth * p.A.transpose()).cast<float>();
  SolveConfig cfg = tight(0.0, 1e-10);
  SolveResult r = solve_weights(p.A, B, cfg);
  EXPECT_LT((r.weights.cast<double>() - truth).cwiseAbs().maxCoeff(), 1e-4);
  // With smoothness the fit trades a little accuracy; a constant pose costs nothing.
  MatR<double> still = truth.row(7).replicate(60, 1);
  cfg.smoothness = 0.1;
  r = solve_weights(p.A, (still * p.A.transpose()).cast<float>(), cfg);
  EXPECT_LT((r.weights.cast<double>() - still).cwiseAbs().maxCoeff(), 1e-4);
  // More keys than measures: the measures are still met exactly.
  const Problem q = random_problem(30, 5, 12, 6, 0.8);
  MatR<double> inside = MatR<double>::Constant(30, 12, 0.3);
  const MatR<float> Bq = (inside * q.A.transpose()).cast<float>();
  const SolveResult rq = solve_weights(q.A, Bq, tight(0.01, 1e-9));
  EXPECT_LT((rq.weights.cast<double>() * q.A.transpose() - Bq.cast<double>()).cwiseAbs().maxCoeff(), 1e-4);
}

TEST(RetargetSolver, KeysWithoutEffectStayZero) {
  Problem p = random_problem(80, 5, 10, 7);
  p.A.col(2).setZero();
  p.A.col(6) *= 1e-12;  // numerically nothing
  const SolveResult r = solve_weights(p.A, p.B, tight(0.01, 1e-5));
  EXPECT_EQ(r.weights.col(2).cwiseAbs().maxCoeff(), 0.f);
  EXPECT_EQ(r.weights.col(6).cwiseAbs().maxCoeff(), 0.f);
  EXPECT_GT(r.weights.cwiseAbs().maxCoeff(), 0.1f);
  // no key at all moves a measure
  const SolveResult none = solve_weights(MatR<double>::Zero(5, 4), p.B, SolveConfig{});
  EXPECT_TRUE(none.converged);
  EXPECT_EQ(none.weights.cwiseAbs().maxCoeff(), 0.f);
  EXPECT_NEAR(none.objective, p.B.cast<double>().squaredNorm(), 1e-9 * p.B.cast<double>().squaredNorm());
}

TEST(RetargetSolver, MeasureWeights) {
  const Problem p = random_problem(60, 6, 10, 8);
  SolveConfig cfg = tight(0.02, 1e-4);
  cfg.measure_weights = {1, 1, 0, 1, 1, 1};  // the third measure ignored
  const SolveResult r = solve_weights(p.A, p.B, cfg);
  Problem q;
  q.A.resize(5, p.A.cols());
  q.B.resize(p.B.rows(), 5);
  for (int i = 0, j = 0; i < 6; ++i)
    if (i != 2) {
      q.A.row(j) = p.A.row(i);
      q.B.col(j++) = p.B.col(i);
    }
  const SolveResult s = solve_weights(q.A, q.B, tight(0.02, 1e-4));
  EXPECT_LT((r.weights - s.weights).cwiseAbs().maxCoeff(), 1e-5f);
  // a heavier measure is fitted more closely
  SolveConfig heavy = tight(0.02, 1e-4);
  heavy.measure_weights = {100, 1, 1, 1, 1, 1};
  const SolveResult h = solve_weights(p.A, p.B, heavy);
  const SolveResult u = solve_weights(p.A, p.B, tight(0.02, 1e-4));
  auto err0 = [&](const SolveResult& x) {
    return (x.weights.cast<double>() * p.A.row(0).transpose() - p.B.col(0).cast<double>()).squaredNorm();
  };
  EXPECT_LT(err0(h), err0(u));
  EXPECT_LT(kkt_violation(p, h.weights.cast<double>(), heavy), 1e-4);
}

TEST(RetargetSolver, FrameWeights) {
  const Problem p = random_problem(120, 6, 10, 14);
  SolveConfig cfg = tight(0.2, 1e-4);
  cfg.tolerance = 1e-9;
  const SolveResult u = solve_weights(p.A, p.B, cfg);
  cfg.frame_weights.assign(120, 1.0);
  for (int t = 40; t < 44; ++t) cfg.frame_weights[size_t(t)] = 30.0;
  const SolveResult r = solve_weights(p.A, p.B, cfg);
  ASSERT_TRUE(r.converged);
  // the optimum of the weighted objective (KKT), and the heavy frames fitted more closely
  const double scale = gradient(p, MatR<double>::Zero(120, p.A.cols()), cfg).cwiseAbs().maxCoeff();
  EXPECT_LT(kkt_violation(p, r.weights.cast<double>(), cfg), 1e-5 * scale);
  EXPECT_NEAR(r.objective, objective(p.A, p.B, r.weights, cfg), 1e-12 * (1 + r.objective));
  auto err = [&](const SolveResult& x) {
    return (x.weights.cast<double>() * p.A.transpose() - p.B.cast<double>()).middleRows(40, 4).squaredNorm();
  };
  EXPECT_LT(err(r), 0.5 * err(u));
  // all ones is the unweighted problem
  cfg.frame_weights.assign(120, 1.0);
  EXPECT_LT((solve_weights(p.A, p.B, cfg).weights - u.weights).cwiseAbs().maxCoeff(), 1e-6f);
}

TEST(RetargetSolver, ProgressAndCancel) {
  const Problem p = random_problem(300, 6, 12, 9);
  SolveConfig cfg = tight(0.05, 1e-4);
  std::vector<std::pair<int64_t, int64_t>> calls;
  const SolveResult r =
      solve_weights(p.A, p.B, cfg, [&](int64_t done, int64_t total) { calls.emplace_back(done, total); });
  ASSERT_EQ(int(calls.size()), r.sweeps);
  for (size_t i = 0; i < calls.size(); ++i) {
    EXPECT_EQ(calls[i].first, int64_t(i) + 1);
    EXPECT_EQ(calls[i].second, cfg.max_sweeps);
  }
  int polls = 0;
  EXPECT_THROW(solve_weights(p.A, p.B, cfg, {}, [&] { return ++polls >= 3; }), Cancelled);
  EXPECT_EQ(polls, 3);
}

TEST(RetargetSolver, RefusesBadInput) {
  const Problem p = random_problem(10, 4, 5, 11);
  const SolveConfig ok;
  EXPECT_THROW(solve_weights(p.A, MatR<float>(10, 3), ok), InvalidArgument);      // measures differ
  EXPECT_THROW(solve_weights(p.A, MatR<float>(0, 4), ok), InvalidArgument);       // no frames
  EXPECT_THROW(solve_weights(MatR<double>(0, 5), MatR<float>(10, 0), ok), InvalidArgument);
  MatR<float> nan = p.B;
  nan(3, 1) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(solve_weights(p.A, nan, ok), InvalidArgument);
  MatR<double> inf = p.A;
  inf(0, 0) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(solve_weights(inf, p.B, ok), InvalidArgument);
  auto refuses = [&](auto edit) {
    SolveConfig cfg;
    edit(cfg);
    EXPECT_THROW(solve_weights(p.A, p.B, cfg), InvalidArgument);
  };
  refuses([](SolveConfig& c) { c.ridge = 0; });
  refuses([](SolveConfig& c) { c.ridge = -1; });
  refuses([](SolveConfig& c) { c.smoothness = -0.1; });
  refuses([](SolveConfig& c) { c.smoothness = std::numeric_limits<double>::quiet_NaN(); });
  refuses([](SolveConfig& c) { c.measure_weights = {1, 1, 1}; });
  refuses([](SolveConfig& c) { c.measure_weights = {0, 0, 0, 0}; });
  refuses([](SolveConfig& c) { c.measure_weights = {1, -1, 1, 1}; });
  refuses([](SolveConfig& c) { c.max_sweeps = 0; });
  refuses([](SolveConfig& c) { c.frame_weights = {1, 1}; });  // not one per frame
  refuses([](SolveConfig& c) { c.frame_weights.assign(10, 1.0); c.frame_weights[4] = 0; });
  refuses([](SolveConfig& c) { c.frame_weights.assign(10, std::numeric_limits<double>::infinity()); });
  refuses([](SolveConfig& c) { c.tolerance = 0; });
  MatR<double> many = MatR<double>::Ones(65, 3);
  EXPECT_THROW(solve_weights(many, MatR<float>::Zero(4, 65), ok), InvalidArgument);
}

TEST(RetargetSolver, FitsTheRigsMotionOnTheDemoHead) {
  // End to end: keys are the rig's channels measured on the demo head; the targets are a
  // blend of them. The solver finds the blend back.
  const MouthLandmarks lm = mouth_landmarks(head().mesh.V, head().mouth_loop);
  // (spread is left out: in the measures it is a mix of round and protrude)
  const std::vector<articulation::Channel> keys = {articulation::kJaw, articulation::kRound, articulation::kProtrude,
                                                   articulation::kClose, articulation::kTuck};
  MatR<double> A(kMeasures, int64_t(keys.size()));
  for (size_t k = 0; k < keys.size(); ++k) A.col(int64_t(k)) = rig_measures(lm, channel(keys[k])).cast<double>();
  MatR<float> B(40, kMeasures);
  MatR<double> truth(40, int64_t(keys.size()));
  for (int t = 0; t < 40; ++t) {
    articulation::Target a{};
    for (size_t k = 0; k < keys.size(); ++k) {
      truth(t, int64_t(k)) = 0.5 + 0.45 * std::sin(0.2 * t + 1.7 * double(k));
      a[size_t(keys[k])] = float(truth(t, int64_t(k)));
    }
    MatR<float> sum = MatR<float>::Zero(head().mesh.V.rows(), 3);
    for (size_t k = 0; k < keys.size(); ++k) sum += a[size_t(keys[k])] * demo_rig().displacement(channel(keys[k]));
    B.row(t) = measures_of(lm, sum).transpose();
  }
  const SolveResult r = solve_weights(A, B, tight(0.0, 1e-9));
  EXPECT_LT((r.weights.cast<double>() - truth).cwiseAbs().maxCoeff(), 2e-3);
}
