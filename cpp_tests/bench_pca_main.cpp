// Standalone benchmark of the randomized PCA at VOCASET scale (not a test: no timing
// assertions, and not matched by the test_*.cpp glob).
//
// 82,000 rows x 15,069 columns (4.9 GB as float32) of synthetic low-rank-plus-noise
// data, generated chunk by chunk inside the RowSource (the matrix is never stored):
// row r = a_r * P[p(r)] + noise_r. P holds 256 prototype rows sum_t c_t b_t over 16
// orthonormal planted directions b_t, with coefficients of decaying scale, so the
// signal has rank 16; a_r (unit variance) and p(r) come from a counter-based hash;
// noise_r is the window [o(r), o(r) + dim) of one fixed table of 2^22 uniform values
// (o(r) a hash too; uncorrelated across rows). This keeps the source about as cheap as
// a memory-bound displacement source (one pass costs ~0.4 s here), and any chunk can be
// regenerated identically.
//
// Build: the CMake target gdpnet_bench_pca, or from the repository root
//   g++ -std=c++17 -O3 -DNDEBUG -DEIGEN_DONT_PARALLELIZE -march=native -fopenmp
//       -Inative/include -isystem /usr/include/eigen3 native/src/model/pca.cpp
//       cpp_tests/bench_pca_main.cpp -o /tmp/bench_pca
// Usage: bench_pca [power_iterations=2] [chunk_rows=2048] [threads=0]
// Prints on stdout one JSON line per metric:
//   {"name":"pca_init_s","value":...,"unit":"s"}  wall time of pca_top_components
//   {"name":"pca_peak_mib","value":...,"unit":"MiB"}  peak resident set (VmHWM)
// and on stderr the source's own cost per pass and the accuracy on the planted basis.

#include <Eigen/QR>
#include <Eigen/SVD>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "gdpnet/model/pca.h"

namespace {

constexpr int64_t kRows = 82000;
constexpr int64_t kDim = 15069;
constexpr int kPlanted = 16;
constexpr float kNoise = 0.01f;
constexpr int64_t kTable = int64_t{1} << 22;
constexpr int kPrototypes = 256;

/// 32-bit integer hash with good avalanche (counter-based random numbers).
inline uint32_t mix(uint32_t h) {
  h ^= h >> 16;
  h *= 0x7FEB352Du;
  h ^= h >> 15;
  h *= 0x846CA68Bu;
  h ^= h >> 16;
  return h;
}

/// Uniform value in [-1, 1) from a hash.
inline float uniform(uint32_t h) {
  return static_cast<float>(static_cast<int32_t>(h)) * 4.656613e-10f;
}

/// Synthetic data: the planted basis, the prototypes, the noise table, and the
/// generator of any chunk.
struct Synthetic {
  gdpnet::MatR<float> basis;       // (kPlanted, kDim), orthonormal rows
  gdpnet::MatR<float> prototypes;  // (kPrototypes, kDim), in the span of the basis
  std::vector<float> noise;        // kTable uniform values in [-kNoise, kNoise)

  /// Draws the planted basis from a seeded Gaussian, orthonormalises it, and builds
  /// the prototypes and the noise table.
  Synthetic() {
    std::mt19937_64 rng(12345);
    std::normal_distribution<double> normal(0.0, 1.0);
    Eigen::MatrixXd g(kDim, kPlanted);
    for (int t = 0; t < kPlanted; ++t)
      for (int64_t j = 0; j < kDim; ++j) g(j, t) = normal(rng);
    Eigen::HouseholderQR<Eigen::MatrixXd> qr(g);
    Eigen::MatrixXd q = Eigen::MatrixXd::Identity(kDim, kPlanted);
    q.applyOnTheLeft(qr.householderQ());
    basis = q.transpose().cast<float>();

    gdpnet::MatR<float> coeffs(kPrototypes, kPlanted);
    for (int p = 0; p < kPrototypes; ++p)
      for (int t = 0; t < kPlanted; ++t)
        coeffs(p, t) = 10.0f * std::exp(-t / 3.0f) *
                       uniform(mix(static_cast<uint32_t>(p * kPlanted + t) + 1u));
    prototypes = coeffs * basis;

    noise.resize(kTable);
    for (int64_t i = 0; i < kTable; ++i)
      noise[i] = kNoise * uniform(mix(static_cast<uint32_t>(i) * 0x85EBCA77u + 0xA511E9B3u));
  }

  /// Writes rows [begin, begin + rows) into `out` (row-major, kDim floats per row).
  void fill(int64_t begin, int64_t rows, float* out) const {
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < rows; ++i) {
      const uint32_t r = static_cast<uint32_t>(begin + i);
      const uint32_t h = mix(r * 0x9E3779B1u + 0x632BE5ABu);
      const float a = 1.7320508f * uniform(mix(h));  // unit variance
      const float* proto = prototypes.data() + static_cast<int64_t>(h % kPrototypes) * kDim;
      const float* table = noise.data() + mix(r ^ 0xA511E9B3u) % (kTable - kDim);
      float* row = out + i * kDim;
      for (int64_t j = 0; j < kDim; ++j) row[j] = a * proto[j] + table[j];
    }
  }
};

/// Peak resident set size of this process in MiB (VmHWM), or -1 if unavailable.
double peak_rss_mib() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::strtod(line.c_str() + 6, nullptr) / 1024.0;
  }
  return -1.0;
}

/// CPU seconds used by this process so far (all threads).
double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

/// Seconds elapsed since `t0`.
double since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

/// Runs the benchmark; see the file comment for arguments and output.
int main(int argc, char** argv) {
  gdpnet::PcaConfig cfg;
  cfg.components = 50;
  if (argc > 1) cfg.power_iterations = std::atoi(argv[1]);
  if (argc > 2) cfg.chunk_rows = std::atoll(argv[2]);
  if (argc > 3) cfg.threads = std::atoi(argv[3]);

  const Synthetic data;
  const gdpnet::RowSource source = [&data](int64_t begin, int64_t rows, float* out) {
    data.fill(begin, rows, out);
  };

  // Cost of the source alone over one pass (the PCA makes 2 + 2 * power_iterations).
  {
    gdpnet::MatR<float> buf(cfg.chunk_rows, kDim);
    const auto t0 = std::chrono::steady_clock::now();
    for (int64_t b = 0; b < kRows; b += cfg.chunk_rows)
      data.fill(b, std::min(cfg.chunk_rows, kRows - b), buf.data());
    std::fprintf(stderr, "source alone: %.3f s per pass over the data\n", since(t0));
  }

  const double cpu0 = cpu_seconds();
  const auto t0 = std::chrono::steady_clock::now();
  const gdpnet::PcaResult r = gdpnet::pca_top_components(kRows, kDim, source, cfg);
  const double seconds = since(t0);
  const double cpu = cpu_seconds() - cpu0;

  // Accuracy: cosines of the principal angles between the top-16 components and the
  // planted basis (1 = same subspace).
  const Eigen::MatrixXd overlap =
      r.components.topRows(kPlanted).cast<double>() * data.basis.cast<double>().transpose();
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(overlap);
  const Eigen::MatrixXd gram =
      r.components.cast<double>() * r.components.cast<double>().transpose();
  std::fprintf(stderr,
               "power_iterations=%d chunk_rows=%lld randomized=%d cpu=%.2f s (%.2f cores busy)\n"
               "min cos(principal angle) top-%d vs planted: %.9f\n"
               "orthonormality error: %.3g\n"
               "singular values: s1=%.4g s16=%.4g s17=%.4g s50=%.4g\n",
               cfg.power_iterations, static_cast<long long>(cfg.chunk_rows), r.randomized ? 1 : 0,
               cpu, cpu / seconds, kPlanted, svd.singularValues().minCoeff(),
               (gram - Eigen::MatrixXd::Identity(gram.rows(), gram.cols())).cwiseAbs().maxCoeff(),
               r.singular_values(0), r.singular_values(15), r.singular_values(16),
               r.singular_values(49));

  std::printf("{\"name\":\"pca_init_s\",\"value\":%.3f,\"unit\":\"s\"}\n", seconds);
  std::printf("{\"name\":\"pca_peak_mib\",\"value\":%.1f,\"unit\":\"MiB\"}\n", peak_rss_mib());
  return 0;
}
