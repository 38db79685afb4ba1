// Tests of gdpnet::pca_top_components (native/src/model/pca.cpp): both paths against a
// double-precision SVD of the centred matrix, chunking, determinism, rank deficiency,
// scale invariance, argument and data errors, cancellation.

#include <gtest/gtest.h>

#include <Eigen/QR>
#include <Eigen/SVD>

#include "gdpnet/model/pca.h"

#ifdef _OPENMP
#include <omp.h>
#endif

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>

namespace {

using gdpnet::MatR;
using gdpnet::PcaConfig;
using gdpnet::PcaResult;
using gdpnet::VecX;
using MatD = Eigen::MatrixXd;

/// RowSource serving rows of an in-memory matrix (which must outlive the source).
gdpnet::RowSource source_of(const MatR<float>& x) {
  return [&x](int64_t begin, int64_t rows, float* out) {
    std::memcpy(out, x.data() + begin * x.cols(), sizeof(float) * rows * x.cols());
  };
}

/// Gaussian matrix with a seeded generator.
MatD gaussian(int64_t rows, int64_t cols, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  MatD m(rows, cols);
  for (int64_t j = 0; j < cols; ++j)
    for (int64_t i = 0; i < rows; ++i) m(i, j) = normal(rng);
  return m;
}

/// Random matrix with orthonormal columns (rows x cols, rows >= cols).
MatD orthonormal(int64_t rows, int64_t cols, uint64_t seed) {
  Eigen::HouseholderQR<MatD> qr(gaussian(rows, cols, seed));
  return qr.householderQ() * MatD::Identity(rows, cols);
}

/// U diag(s) V^T + offset + noise * Gaussian, as float rows; s given, U and V random.
MatR<float> spectrum_matrix(int64_t rows, int64_t dim, const VecX<double>& s, double noise,
                            uint64_t seed, double offset = 0.0) {
  const int64_t r = s.size();
  const MatD u = orthonormal(rows, r, seed);
  const MatD v = orthonormal(dim, r, seed + 1);
  MatD x = u * s.asDiagonal() * v.transpose();
  if (noise > 0) x += noise * gaussian(rows, dim, seed + 2);
  x.array() += offset;
  return x.cast<float>();
}

/// Reference: singular values and right singular vectors (columns) of the centred data.
struct Reference {
  VecX<double> mean;
  VecX<double> s;
  MatD v;
};

/// Double-precision SVD of the (optionally) centred matrix.
Reference reference_svd(const MatR<float>& x, bool center = true) {
  MatD d = x.cast<double>();
  Reference ref;
  ref.mean = center ? VecX<double>(d.colwise().mean().transpose()) : VecX<double>::Zero(d.cols());
  d.rowwise() -= ref.mean.transpose();
  Eigen::BDCSVD<MatD> svd(d, Eigen::ComputeThinV);
  ref.s = svd.singularValues();
  ref.v = svd.matrixV();
  return ref;
}

/// Expects the rows of `c` to be orthonormal to `tol`.
void expect_orthonormal(const MatR<float>& c, double tol) {
  const MatD g = c.cast<double>() * c.cast<double>().transpose();
  const double err = (g - MatD::Identity(c.rows(), c.rows())).cwiseAbs().maxCoeff();
  EXPECT_LT(err, tol) << "rows not orthonormal";
}

/// Expects component i to equal reference vector i up to sign (1 - |dot| < tol) for
/// the first `count` components, and singular values to agree to `rel` relative.
void expect_matches(const PcaResult& r, const Reference& ref, int count, double tol, double rel) {
  for (int i = 0; i < count; ++i) {
    const double dot = r.components.row(i).cast<double>().dot(ref.v.col(i));
    EXPECT_LT(1.0 - std::abs(dot), tol) << "component " << i;
    EXPECT_NEAR(r.singular_values(i), ref.s(i), rel * ref.s(0)) << "singular value " << i;
  }
}

/// Expects each row's largest-magnitude entry to be positive.
void expect_sign_convention(const MatR<float>& c) {
  for (Eigen::Index i = 0; i < c.rows(); ++i) {
    Eigen::Index at = 0;
    c.row(i).cwiseAbs().maxCoeff(&at);
    EXPECT_GT(c(i, at), 0.0f) << "row " << i;
  }
}

/// Geometric spectrum s_i = scale * ratio^i, i < n.
VecX<double> geometric(int n, double scale, double ratio) {
  VecX<double> s(n);
  for (int i = 0; i < n; ++i) s(i) = scale * std::pow(ratio, i);
  return s;
}

TEST(Pca, ExactTallMatchesSvd) {
  const MatR<float> x = spectrum_matrix(200, 30, geometric(30, 10.0, 0.8), 0.0, 11, 3.0);
  PcaConfig cfg;
  cfg.components = 10;
  cfg.chunk_rows = 64;  // 4 chunks, the last one partial
  const PcaResult r = gdpnet::pca_top_components(200, 30, source_of(x), cfg);
  const Reference ref = reference_svd(x);
  EXPECT_FALSE(r.randomized);
  ASSERT_EQ(r.components.rows(), 10);
  ASSERT_EQ(r.components.cols(), 30);
  ASSERT_EQ(r.singular_values.size(), 10);
  EXPECT_LT((r.mean.cast<double>() - ref.mean).cwiseAbs().maxCoeff(), 1e-5);
  expect_orthonormal(r.components, 1e-5);
  expect_matches(r, ref, 10, 1e-5, 1e-5);
  expect_sign_convention(r.components);
}

TEST(Pca, ExactWideMatchesSvd) {
  // 20 x 300: the rows x rows Gram path; chunk 7 exercises the chunk-pair blocks.
  const MatR<float> x = spectrum_matrix(20, 300, geometric(20, 5.0, 0.75), 0.0, 21, -1.0);
  const Reference ref = reference_svd(x);
  for (int64_t chunk : {int64_t{7}, int64_t{2048}}) {
    PcaConfig cfg;
    cfg.components = 12;
    cfg.chunk_rows = chunk;
    const PcaResult r = gdpnet::pca_top_components(20, 300, source_of(x), cfg);
    EXPECT_FALSE(r.randomized);
    EXPECT_LT((r.mean.cast<double>() - ref.mean).cwiseAbs().maxCoeff(), 1e-5);
    expect_orthonormal(r.components, 1e-5);
    expect_matches(r, ref, 12, 1e-5, 1e-5);
    expect_sign_convention(r.components);
  }
}

TEST(Pca, UncentredMatchesSvd) {
  const MatR<float> x = spectrum_matrix(150, 40, geometric(40, 4.0, 0.85), 0.0, 31, 0.5);
  PcaConfig cfg;
  cfg.components = 8;
  cfg.center = false;
  const PcaResult r = gdpnet::pca_top_components(150, 40, source_of(x), cfg);
  const Reference ref = reference_svd(x, false);
  EXPECT_EQ(r.mean.cwiseAbs().maxCoeff(), 0.0f);
  expect_orthonormal(r.components, 1e-5);
  expect_matches(r, ref, 8, 1e-5, 1e-5);
}

TEST(Pca, RandomizedMatchesExact) {
  // Decaying spectrum s_i = exp(-i / 5) plus small noise, 3000 x 500.
  VecX<double> s(60);
  for (int i = 0; i < 60; ++i) s(i) = std::exp(-i / 5.0);
  const MatR<float> x = spectrum_matrix(3000, 500, 30.0 * s, 1e-5, 41, 0.25);
  const Reference ref = reference_svd(x);

  PcaConfig cfg;
  cfg.components = 10;
  cfg.chunk_rows = 512;
  cfg.force_randomized = true;
  const PcaResult r = gdpnet::pca_top_components(3000, 500, source_of(x), cfg);
  EXPECT_TRUE(r.randomized);
  expect_orthonormal(r.components, 1e-5);
  expect_matches(r, ref, 10, 1e-6, 1e-4);  // 1 - |cos| < 1e-6: angle < 1.5e-3
  expect_sign_convention(r.components);
  EXPECT_LT((r.mean.cast<double>() - ref.mean).cwiseAbs().maxCoeff(), 1e-6);

  // The exact path on the same data agrees as well.
  cfg.force_randomized = false;
  const PcaResult e = gdpnet::pca_top_components(3000, 500, source_of(x), cfg);
  EXPECT_FALSE(e.randomized);
  expect_matches(e, ref, 10, 1e-6, 1e-5);
}

TEST(Pca, RandomizedWithoutPowerIterationsIsClose) {
  const MatR<float> x = spectrum_matrix(800, 300, geometric(40, 10.0, 0.7), 1e-6, 51);
  const Reference ref = reference_svd(x);
  PcaConfig cfg;
  cfg.components = 5;
  cfg.oversample = 15;
  cfg.power_iterations = 0;
  cfg.force_randomized = true;
  const PcaResult r = gdpnet::pca_top_components(800, 300, source_of(x), cfg);
  expect_orthonormal(r.components, 1e-5);
  expect_matches(r, ref, 5, 1e-4, 1e-3);
}

TEST(Pca, ChunkSizeDoesNotMatterAndSeedIsDeterministic) {
  const MatR<float> x = spectrum_matrix(600, 200, geometric(30, 8.0, 0.8), 1e-4, 61, 1.0);
  PcaConfig cfg;
  cfg.components = 8;
  cfg.force_randomized = true;
  cfg.seed = 7;
  cfg.chunk_rows = 600;
  const PcaResult whole = gdpnet::pca_top_components(600, 200, source_of(x), cfg);
  for (int64_t chunk : {int64_t{1}, int64_t{37}, int64_t{256}}) {
    cfg.chunk_rows = chunk;
    const PcaResult r = gdpnet::pca_top_components(600, 200, source_of(x), cfg);
    EXPECT_LT((r.components - whole.components).cwiseAbs().maxCoeff(), 1e-4) << "chunk " << chunk;
    EXPECT_LT((r.singular_values - whole.singular_values).cwiseAbs().maxCoeff(),
              1e-5 * whole.singular_values(0));
  }
  // Same seed, same everything: bit-identical, on both paths.
  for (bool randomized : {true, false}) {
    cfg.force_randomized = randomized;
    cfg.chunk_rows = 64;
    const PcaResult a = gdpnet::pca_top_components(600, 200, source_of(x), cfg);
    const PcaResult b = gdpnet::pca_top_components(600, 200, source_of(x), cfg);
    ASSERT_EQ(a.components.size(), b.components.size());
    EXPECT_EQ(0, std::memcmp(a.components.data(), b.components.data(),
                             sizeof(float) * a.components.size()));
    EXPECT_EQ(0, std::memcmp(a.singular_values.data(), b.singular_values.data(),
                             sizeof(double) * a.singular_values.size()));
  }
}

TEST(Pca, RankDeficientFillsOrthonormalRows) {
  // Rank 3 (after centring): k beyond the rank on every path.
  const MatR<float> x =
      spectrum_matrix(100, 40, VecX<double>::LinSpaced(3, 6.0, 2.0), 0.0, 71, 2.0);
  const Reference ref = reference_svd(x);
  for (bool randomized : {false, true}) {
    for (int k : {10, 40}) {
      PcaConfig cfg;
      cfg.components = k;
      cfg.force_randomized = randomized;
      cfg.chunk_rows = 33;
      const PcaResult r = gdpnet::pca_top_components(100, 40, source_of(x), cfg);
      ASSERT_EQ(r.components.rows(), k);
      expect_orthonormal(r.components, 1e-5);
      expect_matches(r, ref, 3, 1e-5, 1e-4);
      for (int i = 3; i < k; ++i) EXPECT_EQ(r.singular_values(i), 0.0) << "k " << k << " i " << i;
      expect_sign_convention(r.components);
    }
  }
  // Fewer rows than components (wide path): 5 rows, rank 4 after centring, k = 12.
  const MatR<float> w = spectrum_matrix(5, 50, VecX<double>::LinSpaced(5, 5.0, 1.0), 0.0, 72);
  for (bool randomized : {false, true}) {
    PcaConfig cfg;
    cfg.components = 12;
    cfg.force_randomized = randomized;
    const PcaResult r = gdpnet::pca_top_components(5, 50, source_of(w), cfg);
    ASSERT_EQ(r.components.rows(), 12);
    expect_orthonormal(r.components, 1e-5);
    const Reference wref = reference_svd(w);
    expect_matches(r, wref, 4, 1e-5, 1e-4);
    for (int i = 4; i < 12; ++i) EXPECT_EQ(r.singular_values(i), 0.0);
  }
  // A single row: nothing to find, every component is a filled direction.
  const MatR<float> one = MatR<float>::Constant(1, 6, 1.5f);
  PcaConfig cfg;
  cfg.components = 6;
  const PcaResult r = gdpnet::pca_top_components(1, 6, source_of(one), cfg);
  expect_orthonormal(r.components, 1e-5);
  EXPECT_EQ(r.singular_values.cwiseAbs().maxCoeff(), 0.0);
  EXPECT_FLOAT_EQ(r.mean(0), 1.5f);
}

TEST(Pca, ScaleInvariant) {
  const MatR<float> x = spectrum_matrix(300, 60, geometric(30, 1.0, 0.8), 1e-4, 81, 0.3);
  for (bool randomized : {false, true}) {
    PcaConfig cfg;
    cfg.components = 6;
    cfg.force_randomized = randomized;
    const PcaResult base = gdpnet::pca_top_components(300, 60, source_of(x), cfg);
    for (double scale : {1e6, 1e-6}) {
      const MatR<float> xs = (x.cast<double>() * scale).cast<float>();
      const PcaResult r = gdpnet::pca_top_components(300, 60, source_of(xs), cfg);
      EXPECT_LT((r.components - base.components).cwiseAbs().maxCoeff(), 1e-4)
          << "scale " << scale << (randomized ? " randomized" : " exact");
      for (int i = 0; i < 6; ++i)
        EXPECT_NEAR(r.singular_values(i) / scale, base.singular_values(i),
                    1e-5 * base.singular_values(0));
    }
  }
}

TEST(Pca, ThreadsSettingIsRestored) {
  const MatR<float> x = spectrum_matrix(400, 100, geometric(20, 3.0, 0.7), 1e-4, 91);
  PcaConfig cfg;
  cfg.components = 5;
  cfg.force_randomized = true;
  const PcaResult base = gdpnet::pca_top_components(400, 100, source_of(x), cfg);
#ifdef _OPENMP
  const int before = omp_get_max_threads();
#endif
  cfg.threads = 1;
  const PcaResult one = gdpnet::pca_top_components(400, 100, source_of(x), cfg);
#ifdef _OPENMP
  EXPECT_EQ(omp_get_max_threads(), before);
#endif
  EXPECT_LT((one.components - base.components).cwiseAbs().maxCoeff(), 1e-4);
}

/// Expects `f` to throw InvalidArgument whose message contains `needle`.
template <typename F>
void expect_invalid(F&& f, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "no exception, expected one mentioning '" << needle << "'";
  } catch (const gdpnet::InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(Pca, BadArgumentsThrow) {
  const MatR<float> x = MatR<float>::Random(10, 4);
  const auto src = source_of(x);
  PcaConfig cfg;
  cfg.components = 2;
  expect_invalid([&] { gdpnet::pca_top_components(0, 4, src, cfg); }, "rows");
  expect_invalid([&] { gdpnet::pca_top_components(10, 0, src, cfg); }, "dim");
  expect_invalid([&] { gdpnet::pca_top_components(10, 4, nullptr, cfg); }, "source");
  PcaConfig bad = cfg;
  bad.components = 0;
  expect_invalid([&] { gdpnet::pca_top_components(10, 4, src, bad); }, "components");
  bad.components = 5;
  expect_invalid([&] { gdpnet::pca_top_components(10, 4, src, bad); }, "exceed dim");
  bad = cfg;
  bad.chunk_rows = 0;
  expect_invalid([&] { gdpnet::pca_top_components(10, 4, src, bad); }, "chunk_rows");
  bad = cfg;
  bad.oversample = -1;
  expect_invalid([&] { gdpnet::pca_top_components(10, 4, src, bad); }, "oversample");
  bad = cfg;
  bad.power_iterations = -1;
  expect_invalid([&] { gdpnet::pca_top_components(10, 4, src, bad); }, "power_iterations");
  bad = cfg;
  bad.threads = -2;
  expect_invalid([&] { gdpnet::pca_top_components(10, 4, src, bad); }, "threads");
}

TEST(Pca, NonFiniteDataNamesTheRow) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  struct Case {
    int64_t rows, dim;
    bool randomized;
  };
  for (const Case& c : {Case{50, 8, false}, Case{6, 40, false}, Case{50, 8, true}}) {
    for (float bad : {nan, inf, -inf}) {
      MatR<float> x = MatR<float>::Random(c.rows, c.dim);
      const int64_t row = c.rows - 3;
      x(row, 2) = bad;
      PcaConfig cfg;
      cfg.components = 3;
      cfg.chunk_rows = 4;
      cfg.force_randomized = c.randomized;
      expect_invalid([&] { gdpnet::pca_top_components(c.rows, c.dim, source_of(x), cfg); },
                     "row " + std::to_string(row));
    }
  }
}

TEST(Pca, CancelThrowsCancelled) {
  const MatR<float> x = MatR<float>::Random(100, 10);
  for (bool randomized : {false, true}) {
    PcaConfig cfg;
    cfg.components = 3;
    cfg.chunk_rows = 10;
    cfg.force_randomized = randomized;
    int calls = 0;
    const gdpnet::CancelFn cancel = [&calls] { return ++calls > 3; };
    try {
      gdpnet::pca_top_components(100, 10, source_of(x), cfg, cancel);
      ADD_FAILURE() << "not cancelled";
    } catch (const gdpnet::Cancelled& e) {
      EXPECT_STREQ(e.what(), "PCA cancelled");
    }
    EXPECT_EQ(calls, 4);
    // A callback that never cancels changes nothing.
    const PcaResult r =
        gdpnet::pca_top_components(100, 10, source_of(x), cfg, [] { return false; });
    expect_orthonormal(r.components, 1e-5);
  }
}

}  // namespace
