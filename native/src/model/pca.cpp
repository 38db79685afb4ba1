// Principal components of a streamed data matrix (see gdpnet/pca.h).
//
// Two paths:
//  * exact: the smaller Gram matrix (dim x dim, or rows x rows) of the centred data is
//    formed in double and eigen-decomposed;
//  * randomized: subspace iteration with a Gaussian test matrix (Halko, Martinsson and
//    Tropp, "Finding structure with randomness", 2011, algorithms 4.4 and 5.1). Every
//    pass over the data is one float GEMM per chunk of rows; centring is applied
//    algebraically (a rank-one correction), so chunks are used as the source wrote them.
// Neither path forms the dim x dim covariance of a large problem nor holds the matrix.

#include "gdpnet/model/pca.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Householder>
#include <Eigen/QR>
#include <Eigen/SVD>

#ifdef _OPENMP
#include <omp.h>
#endif

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <utility>

namespace gdpnet {
namespace {

using MatD = Eigen::MatrixXd;  // column-major: tall panels (Y, Z) and QR inputs
using MatF = Eigen::MatrixXf;

/// Singular values at or below this fraction of the largest are reported as 0: the
/// input is float32, so smaller ones are at the level of its rounding and of the float
/// GEMMs, and their directions carry no information.
constexpr double kRelativeRankTol = 1e-6;

/// Columns per block when a chunk is widened to double piecewise (rows-small path).
constexpr int64_t kColumnBlock = 1024;

// Task sizes of the streamed float GEMMs of the randomized path. Each task is one
// single-threaded Eigen GEMM writing its own part of the output, scheduled
// dynamically. On the 2-core development machine this beat Eigen's own parallel GEMM
// (about 145-175 against 60-140 GFLOP/s for the two products), and kept one full
// core's speed when another process took the other core, where Eigen's
// barrier-synchronised GEMM fell to 10-35 GFLOP/s. Outputs are disjoint, so the
// result does not depend on the scheduling. (The project builds Eigen with
// EIGEN_DONT_PARALLELIZE; the remaining Eigen calls, QR and small products, are serial.)
constexpr int64_t kSlabRows = 512;      ///< most rows of X per task of Y = X W
constexpr int64_t kMinSlabRows = 64;    ///< fewest rows of X per task of Y = X W
constexpr int64_t kBlockCols = 1024;    ///< most columns of X per task of Z = X^T Q
constexpr int64_t kMinBlockCols = 128;  ///< fewest columns of X per task of Z = X^T Q
constexpr int64_t kDepthRows = 512;     ///< rows per GEMM inside a task of Z = X^T Q
/// Below this many multiply-adds (or additions) per call a kernel runs on the calling
/// thread alone: waking spinning OpenMP threads costs more than it saves, a lot more
/// when the machine is busy.
constexpr int64_t kMinParallelWork = int64_t{1} << 22;

/// Sets the OpenMP thread count for the lifetime of the object (when `threads` > 0)
/// and restores the previous maximum afterwards, also when an exception escapes.
class ThreadScope {
 public:
  /// Applies `threads` if positive; otherwise leaves OpenMP as it is.
  explicit ThreadScope(int threads) {
#ifdef _OPENMP
    if (threads > 0) {
      saved_ = omp_get_max_threads();
      omp_set_num_threads(threads);
    }
#else
    (void)threads;
#endif
  }
  /// Restores the thread count saved by the constructor.
  ~ThreadScope() {
#ifdef _OPENMP
    if (saved_ > 0) omp_set_num_threads(saved_);
#endif
  }
  ThreadScope(const ThreadScope&) = delete;
  ThreadScope& operator=(const ThreadScope&) = delete;

 private:
  int saved_ = 0;
};

/// Drives the RowSource: one reusable chunk buffer, the cancel check between chunks,
/// and the error for non-finite data.
class ChunkStream {
 public:
  /// Prepares a buffer of min(chunk_rows, rows) rows of `dim` floats.
  ChunkStream(int64_t rows, int64_t dim, int64_t chunk_rows, const RowSource& source,
              const CancelFn& cancel)
      : rows_(rows),
        dim_(dim),
        chunk_(std::min(chunk_rows, rows)),
        source_(source),
        cancel_(cancel),
        buffer_(chunk_, dim) {}

  /// Number of data rows.
  int64_t rows() const { return rows_; }
  /// Number of columns of a row.
  int64_t dim() const { return dim_; }
  /// Rows per chunk (the last chunk may have fewer).
  int64_t chunk_rows() const { return chunk_; }
  /// Number of chunks covering the rows.
  int64_t num_chunks() const { return (rows_ + chunk_ - 1) / chunk_; }

  /// Fetches chunk `index` into the internal buffer (after checking for cancellation)
  /// and returns a view of its rows; the view is valid until the next fetch.
  MapR<float> fetch(int64_t index) {
    if (cancel_ && cancel_()) throw Cancelled("PCA cancelled");
    const int64_t begin = index * chunk_;
    const int64_t n = std::min(chunk_, rows_ - begin);
    source_(begin, n, buffer_.data());
    return MapR<float>(buffer_.data(), n, dim_);
  }

  /// Calls f(begin, block) for every chunk in order, `block` being an
  /// (n x dim) row-major float view of data rows [begin, begin + n).
  template <typename F>
  void for_each(F&& f) {
    for (int64_t c = 0; c < num_chunks(); ++c) f(c * chunk_, fetch(c));
  }

  /// Throws InvalidArgument naming the first row of `block` (starting at data row
  /// `begin`) that holds a non-finite value; if there is none, the data were finite
  /// but a float32 product overflowed, which is reported as well.
  [[noreturn]] void throw_nonfinite(int64_t begin,
                                    const Eigen::Ref<const MatR<float>>& block) const {
    for (int64_t i = 0; i < block.rows(); ++i) {
      for (int64_t j = 0; j < block.cols(); ++j) {
        if (!std::isfinite(block(i, j))) {
          throw InvalidArgument("PCA: non-finite value in data row " + std::to_string(begin + i) +
                                " (column " + std::to_string(j) + ")");
        }
      }
    }
    throw InvalidArgument("PCA: float32 overflow in products of data rows " +
                          std::to_string(begin) + ".." + std::to_string(begin + block.rows() - 1) +
                          " (values too large; rescale the data)");
  }

 private:
  int64_t rows_, dim_, chunk_;
  const RowSource& source_;
  const CancelFn& cancel_;
  MatR<float> buffer_;
};

/// Adds the column sums of the row-major (n x dim) float block `x` to the double
/// accumulators `acc` (dim entries). Parallel over column blocks (disjoint outputs), so
/// each accumulator is summed in a fixed order whatever the thread count or schedule.
void add_column_sums(const float* x, int64_t n, int64_t dim, double* acc) {
  const int64_t block = 512;
  const int64_t nblocks = (dim + block - 1) / block;
#pragma omp parallel for schedule(dynamic) if (nblocks > 1 && n * dim >= kMinParallelWork)
  for (int64_t b = 0; b < nblocks; ++b) {
    const int64_t j0 = b * block;
    const int64_t j1 = std::min(dim, j0 + block);
    for (int64_t i = 0; i < n; ++i) {
      const float* row = x + i * dim;
      for (int64_t j = j0; j < j1; ++j) acc[j] += static_cast<double>(row[j]);
    }
  }
}

/// One streamed pass computing the column means of the data (double) and checking
/// that every value is finite. Returns the mean, or zeros when `center` is false (the
/// data are still checked).
VecX<double> column_mean(ChunkStream& stream, bool center) {
  VecX<double> sums = VecX<double>::Zero(stream.dim());
  stream.for_each([&](int64_t begin, const auto& block) {
    add_column_sums(block.data(), block.rows(), block.cols(), sums.data());
    if (!sums.allFinite()) stream.throw_nonfinite(begin, block);
  });
  if (!center) return VecX<double>::Zero(stream.dim());
  return sums / static_cast<double>(stream.rows());
}

/// Orthonormal basis (thin Q of a Householder QR) of the columns of `a`, rows >= cols.
MatD orthonormal_columns(MatD a) {
  const Eigen::Index m = a.rows(), n = a.cols();
  Eigen::HouseholderQR<Eigen::Ref<MatD>> qr(a);  // factorises in place
  MatD q = MatD::Identity(m, n);
  q.applyOnTheLeft(qr.householderQ());
  return q;
}

/// Orthogonalises `v` against the first `count` rows of `basis` (assumed orthonormal),
/// twice (classical Gram-Schmidt with re-orthogonalisation), and returns its norm.
double orthogonalise(const MatR<double>& basis, int count, VecX<double>& v) {
  for (int pass = 0; pass < 2 && count > 0; ++pass) {
    const VecX<double> coeffs = basis.topRows(count) * v;
    v.noalias() -= basis.topRows(count).transpose() * coeffs;
  }
  return v.norm();
}

/// Builds the result from candidate directions (rows of `cand`, unit length or
/// nearly so, in decreasing order of `sv`): each is re-orthonormalised against the
/// ones before it; those with a singular value at or below the rank tolerance keep
/// their direction (if still independent) with singular value 0; directions
/// missing up to k are Gram-Schmidt orthogonalised seeded Gaussian vectors with
/// singular value 0. Finally the largest-magnitude entry of each row is made positive.
PcaResult assemble(const MatR<double>& cand, const VecX<double>& sv, int k, uint64_t seed,
                   const VecX<double>& mean, bool randomized) {
  const int64_t dim = mean.size();
  const double smax = sv.size() > 0 ? std::max(sv.maxCoeff(), 0.0) : 0.0;
  const double tol = kRelativeRankTol * smax;

  MatR<double> basis(k, dim);
  VecX<double> values = VecX<double>::Zero(k);
  int count = 0;
  VecX<double> v(dim);
  for (Eigen::Index i = 0; i < cand.rows() && count < k; ++i) {
    v = cand.row(i).transpose();
    const double before = v.norm();
    if (!(before > 0.0)) continue;
    const double after = orthogonalise(basis, count, v);
    if (!(after > 0.5 * before)) continue;  // not independent of those kept
    basis.row(count) = (v / after).transpose();
    values(count) = (sv(i) > tol && smax > 0.0) ? sv(i) : 0.0;
    ++count;
  }

  std::mt19937_64 rng(seed ^ 0x5DEECE66D2B7E151ULL);
  std::normal_distribution<double> normal(0.0, 1.0);
  while (count < k) {
    for (int64_t j = 0; j < dim; ++j) v(j) = normal(rng);
    const double before = v.norm();
    const double after = orthogonalise(basis, count, v);
    if (!(after > 1e-3 * before)) continue;  // (nearly) in the span already: draw again
    basis.row(count) = (v / after).transpose();
    values(count) = 0.0;
    ++count;
  }

  for (int i = 0; i < k; ++i) {
    Eigen::Index at = 0;
    basis.row(i).cwiseAbs().maxCoeff(&at);
    if (basis(i, at) < 0.0) basis.row(i) *= -1.0;
  }

  PcaResult result;
  result.components = basis.cast<float>();
  result.mean = mean.cast<float>();
  result.singular_values = values;
  result.randomized = randomized;
  return result;
}

/// Exact path for dim <= rows: one streamed pass accumulating the Gram matrix of the
/// shifted rows (X - 1 s^T) in double, s being the mean of the first chunk (so the
/// final rank-one correction to the true mean cancels little), then the eigenvectors
/// of the centred Gram matrix are the components.
PcaResult exact_by_covariance(ChunkStream& stream, int k, const PcaConfig& config) {
  const int64_t n = stream.rows(), dim = stream.dim();
  MatD gram = MatD::Zero(dim, dim);
  VecX<double> sums = VecX<double>::Zero(dim);  // of the shifted rows
  VecX<double> shift = VecX<double>::Zero(dim);
  MatD shifted;
  stream.for_each([&](int64_t begin, const auto& block) {
    if (begin == 0 && config.center) {
      shift = block.template cast<double>().colwise().mean().transpose();
    }
    shifted = block.template cast<double>();
    shifted.rowwise() -= shift.transpose();
    const VecX<double> partial = shifted.colwise().sum().transpose();
    if (!partial.allFinite()) stream.throw_nonfinite(begin, block);
    sums += partial;
    gram.selfadjointView<Eigen::Lower>().rankUpdate(shifted.transpose());
  });
  shifted.resize(0, 0);

  VecX<double> mean = VecX<double>::Zero(dim);
  if (config.center) {
    const VecX<double> offset = sums / static_cast<double>(n);  // mean - shift
    mean = shift + offset;
    gram.selfadjointView<Eigen::Lower>().rankUpdate(offset, -static_cast<double>(n));
  }
  // SelfAdjointEigenSolver reads the lower triangle only.
  Eigen::SelfAdjointEigenSolver<MatD> eig(gram);
  if (eig.info() != Eigen::Success) throw std::runtime_error("PCA: eigen-decomposition failed");
  MatR<double> cand(k, dim);
  VecX<double> sv(k);
  for (int i = 0; i < k; ++i) {
    const Eigen::Index col = dim - 1 - i;  // eigenvalues ascend
    cand.row(i) = eig.eigenvectors().col(col).transpose();
    sv(i) = std::sqrt(std::max(eig.eigenvalues()(col), 0.0));
  }
  return assemble(cand, sv, k, config.seed, mean, false);
}

/// Calls f(j0, d) for consecutive column blocks of the float block `x`, with `d` the
/// double copy of columns [j0, j0 + width) minus the corresponding entries of `mean`.
template <typename F>
void for_centred_column_blocks(const Eigen::Ref<const MatR<float>>& x, const VecX<double>& mean,
                               F&& f) {
  MatD d;
  for (int64_t j0 = 0; j0 < x.cols(); j0 += kColumnBlock) {
    const int64_t w = std::min(kColumnBlock, x.cols() - j0);
    d = x.middleCols(j0, w).cast<double>();
    d.rowwise() -= mean.segment(j0, w).transpose();
    f(j0, d);
  }
}

/// Exact path for rows < dim: the rows x rows Gram matrix Xc Xc^T is formed in double
/// block by block (chunk pairs; two chunks held at a time), eigen-decomposed, and the
/// components are recovered as Xc^T u / sigma in one more streamed pass.
PcaResult exact_by_gram(ChunkStream& stream, int k, const PcaConfig& config) {
  const int64_t n = stream.rows(), dim = stream.dim();
  const VecX<double> mean = column_mean(stream, config.center);

  MatD gram = MatD::Zero(n, n);
  const int64_t chunks = stream.num_chunks(), cr = stream.chunk_rows();
  MatR<float> held;  // chunk a, copied out of the stream buffer
  // gram[b-block, a-block] = Xc_b Xc_a^T in double, by column blocks.
  const auto cross = [&](const Eigen::Ref<const MatR<float>>& other, int64_t a0, int64_t b0) {
    const int64_t na = held.rows(), nb = other.rows();
    MatD block = MatD::Zero(nb, na);
    MatD da, db;
    for (int64_t j0 = 0; j0 < dim; j0 += kColumnBlock) {
      const int64_t w = std::min(kColumnBlock, dim - j0);
      da = held.middleCols(j0, w).cast<double>();
      da.rowwise() -= mean.segment(j0, w).transpose();
      db = other.middleCols(j0, w).cast<double>();
      db.rowwise() -= mean.segment(j0, w).transpose();
      block.noalias() += db * da.transpose();
    }
    gram.block(b0, a0, nb, na) = block;
    gram.block(a0, b0, na, nb) = block.transpose();
  };
  for (int64_t a = 0; a < chunks; ++a) {
    held = stream.fetch(a);
    cross(held, a * cr, a * cr);
    for (int64_t b = a + 1; b < chunks; ++b) cross(stream.fetch(b), a * cr, b * cr);
  }

  Eigen::SelfAdjointEigenSolver<MatD> eig(gram);
  if (eig.info() != Eigen::Success) throw std::runtime_error("PCA: eigen-decomposition failed");
  const double lmax = std::max(eig.eigenvalues()(n - 1), 0.0);
  const double ltol = kRelativeRankTol * kRelativeRankTol * lmax;
  int found = 0;  // eigenpairs with a usable singular value, in decreasing order
  while (found < std::min<int64_t>(k, n) && lmax > 0.0 && eig.eigenvalues()(n - 1 - found) > ltol) {
    ++found;
  }

  MatR<double> cand = MatR<double>::Zero(found, dim);
  VecX<double> sv(found);
  if (found > 0) {
    MatD u(n, found);  // columns scaled by 1 / sigma
    for (int i = 0; i < found; ++i) {
      sv(i) = std::sqrt(eig.eigenvalues()(n - 1 - i));
      u.col(i) = eig.eigenvectors().col(n - 1 - i) / sv(i);
    }
    stream.for_each([&](int64_t begin, const auto& block) {
      const int64_t rows_here = block.rows();
      for_centred_column_blocks(block, mean, [&](int64_t j0, const MatD& d) {
        cand.middleCols(j0, d.cols()).noalias() += u.middleRows(begin, rows_here).transpose() * d;
      });
    });
  }
  return assemble(cand, sv, k, config.seed, mean, false);
}

/// Threads of the next parallel region of the calling thread (1 without OpenMP).
int64_t team_threads() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

/// out.topRows(n) = x * w for the (n x dim) chunk `x` and the (dim x l) panel `w`;
/// one task per slab of rows (disjoint outputs).
void chunk_times(const MapR<float>& x, const MatF& w, MatR<float>& out) {
  const int64_t n = x.rows();
  // At least two slabs per thread (small chunks), at most kSlabRows rows per slab.
  const int64_t per_thread = (n + 2 * team_threads() - 1) / (2 * team_threads());
  const int64_t slab = std::max(kMinSlabRows, std::min(kSlabRows, per_thread));
  const int64_t slabs = (n + slab - 1) / slab;
  const bool parallel = slabs > 1 && n * x.cols() * w.cols() >= kMinParallelWork;
#pragma omp parallel for schedule(dynamic) if (parallel)
  for (int64_t s = 0; s < slabs; ++s) {
    const int64_t r0 = s * slab;
    const int64_t r = std::min(slab, n - r0);
    out.middleRows(r0, r).noalias() = x.middleRows(r0, r) * w;
  }
}

/// z += x^T q for the (n x dim) chunk `x` and the matching (n x l) rows `q` of the
/// panel; one task per block of columns of `x` (disjoint rows of z), each summing its
/// depth slabs in float before adding to the double accumulator. Returns false when a
/// partial product is not finite.
bool chunk_transpose_times(const MapR<float>& x, const Eigen::Ref<const MatF>& q, MatD& z) {
  const int64_t n = x.rows(), dim = x.cols(), l = q.cols();
  // At least two blocks per thread (narrow data), at most kBlockCols columns per block.
  const int64_t per_thread = (dim + 2 * team_threads() - 1) / (2 * team_threads());
  const int64_t width = std::max(kMinBlockCols, std::min(kBlockCols, per_thread));
  const int64_t blocks = (dim + width - 1) / width;
  int bad = 0;
  const bool parallel = blocks > 1 && n * dim * l >= kMinParallelWork;
#pragma omp parallel for schedule(dynamic) reduction(| : bad) if (parallel)
  for (int64_t b = 0; b < blocks; ++b) {
    const int64_t c0 = b * width;
    const int64_t w = std::min(width, dim - c0);
    MatF part = MatF::Zero(w, l);
    for (int64_t r0 = 0; r0 < n; r0 += kDepthRows) {
      const int64_t r = std::min(kDepthRows, n - r0);
      part.noalias() += x.block(r0, c0, r, w).transpose() * q.middleRows(r0, r);
    }
    if (!part.allFinite()) bad = 1;
    z.middleRows(c0, w) += part.cast<double>();
  }
  return bad == 0;
}

/// Randomized path: subspace iteration on the centred data with l = k + oversample
/// (at most min(rows, dim)) columns. Passes over the data: 2 + 2 * power_iterations,
/// each one float GEMM per chunk; panels, QR and the final SVD in double.
PcaResult randomized(ChunkStream& stream, int k, const PcaConfig& config) {
  const int64_t n = stream.rows(), dim = stream.dim();
  const int64_t l = std::min<int64_t>({static_cast<int64_t>(k) + config.oversample, n, dim});

  // Gaussian test matrix, deterministic for the seed.
  MatF omega(dim, l);
  {
    std::mt19937_64 rng(config.seed);
    std::normal_distribution<float> normal(0.0f, 1.0f);
    for (int64_t c = 0; c < l; ++c)
      for (int64_t j = 0; j < dim; ++j) omega(j, c) = normal(rng);
  }

  MatR<float> ychunk(stream.chunk_rows(), l);
  VecX<double> mean = VecX<double>::Zero(dim);

  // Y = Xc W = X W - 1 (mean^T W), streamed. In the first pass (first_pass = true)
  // the column sums are accumulated too (mean, finiteness); the mean is applied after.
  const auto times = [&](const MatF& w, bool first_pass) {
    MatD out(n, l);
    stream.for_each([&](int64_t begin, const MapR<float>& block) {
      const int64_t rows_here = block.rows();
      if (first_pass) {
        add_column_sums(block.data(), rows_here, dim, mean.data());
        if (!mean.allFinite()) stream.throw_nonfinite(begin, block);
      }
      chunk_times(block, w, ychunk);
      if (!ychunk.topRows(rows_here).allFinite()) stream.throw_nonfinite(begin, block);
      out.middleRows(begin, rows_here) = ychunk.topRows(rows_here).cast<double>();
    });
    if (first_pass) {
      if (config.center) {
        mean /= static_cast<double>(n);
      } else {
        mean.setZero();
      }
    }
    if (config.center) {
      const Eigen::RowVectorXd shift = mean.transpose() * w.cast<double>();
      out.rowwise() -= shift;
    }
    return out;
  };
  // Z = Xc^T Q = X^T Q - mean (1^T Q), streamed.
  const auto times_transpose = [&](const MatF& q) {
    MatD z = MatD::Zero(dim, l);
    stream.for_each([&](int64_t begin, const MapR<float>& block) {
      if (!chunk_transpose_times(block, q.middleRows(begin, block.rows()), z))
        stream.throw_nonfinite(begin, block);
    });
    if (config.center) {
      const Eigen::RowVectorXd qsum = q.cast<double>().colwise().sum();
      z.noalias() -= mean * qsum;
    }
    return z;
  };

  MatF panel = orthonormal_columns(times(omega, true)).cast<float>();  // Q
  omega.resize(0, 0);
  for (int it = 0; it < config.power_iterations; ++it) {
    panel = orthonormal_columns(times_transpose(panel)).cast<float>();  // Z
    panel = orthonormal_columns(times(panel, false)).cast<float>();     // Q
  }
  // B^T = Xc^T Q (dim x l); its left singular vectors are the components.
  const MatD bt = times_transpose(panel);
  panel.resize(0, 0);
  ychunk.resize(0, 0);

  Eigen::BDCSVD<MatD> svd(bt, Eigen::ComputeThinU);
  const int m = static_cast<int>(std::min<int64_t>(k, l));
  MatR<double> cand(m, dim);
  VecX<double> sv(m);
  for (int i = 0; i < m; ++i) {
    cand.row(i) = svd.matrixU().col(i).transpose();
    sv(i) = svd.singularValues()(i);
  }
  return assemble(cand, sv, k, config.seed, mean, true);
}

}  // namespace

PcaResult pca_top_components(int64_t rows, int64_t dim, const RowSource& source,
                             const PcaConfig& config, const CancelFn& cancel) {
  require(rows >= 1, "PCA: rows must be >= 1, got " + std::to_string(rows));
  require(dim >= 1, "PCA: dim must be >= 1, got " + std::to_string(dim));
  require(config.components >= 1,
          "PCA: components must be >= 1, got " + std::to_string(config.components));
  require(config.components <= dim, "PCA: components (" + std::to_string(config.components) +
                                        ") cannot exceed dim (" + std::to_string(dim) + ")");
  require(config.oversample >= 0,
          "PCA: oversample must be >= 0, got " + std::to_string(config.oversample));
  require(config.power_iterations >= 0,
          "PCA: power_iterations must be >= 0, got " + std::to_string(config.power_iterations));
  require(config.chunk_rows >= 1,
          "PCA: chunk_rows must be >= 1, got " + std::to_string(config.chunk_rows));
  require(config.threads >= 0, "PCA: threads must be >= 0, got " + std::to_string(config.threads));
  require(static_cast<bool>(source), "PCA: the row source is empty");

  ThreadScope threads(config.threads);
  ChunkStream stream(rows, dim, config.chunk_rows, source, cancel);
  const int k = config.components;
  if (!config.force_randomized && std::min(rows, dim) <= config.exact_max_dim) {
    return dim <= rows ? exact_by_covariance(stream, k, config) : exact_by_gram(stream, k, config);
  }
  return randomized(stream, k, config);
}

}  // namespace gdpnet
