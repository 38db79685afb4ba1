// Sparse operators on per-vertex features, and the graph pooling layers of the MGCN
// (down-sampling D and up-sampling U of gdpnet/mesh_hierarchy.h).
//
// Layout of per-vertex activations: (N, B, C) row-major, "vertex-major": the B frames
// of a batch sit side by side in every vertex row, so a sparse (M x N) operator times
// the activations is one pass over the operator with contiguous B*C-float rows
// (the frames are the columns of the dense factor).
//
//   pool forward:   out (M, B, C) = S (M x N) in (N, B, C)
//   pool backward:  din (N, B, C) += S^T (N x M) dout (M, B, C)
#pragma once

#include "gdpnet/common.h"

#include <Eigen/SparseCore>

#include <vector>

namespace gdpnet::layers {

/// A compressed-sparse-row matrix (rows x cols) in scalar T: row r holds
/// val[ptr[r] .. ptr[r+1]) at columns idx[...] (ascending).
template <typename T>
struct Csr {
  int rows = 0, cols = 0;
  std::vector<int> ptr{0}, idx;
  std::vector<T> val;
  Csr() = default;
  /// From an Eigen row-major sparse matrix (any scalar), converted to T.
  template <typename S>
  explicit Csr(const Eigen::SparseMatrix<S, Eigen::RowMajor, int>& m) : rows(int(m.rows())), cols(int(m.cols())) {
    ptr.assign(size_t(rows) + 1, 0);
    for (int r = 0; r < rows; ++r) {
      for (typename Eigen::SparseMatrix<S, Eigen::RowMajor, int>::InnerIterator it(m, r); it; ++it) {
        idx.push_back(int(it.col()));
        val.push_back(T(it.value()));
      }
      ptr[size_t(r) + 1] = int(idx.size());
    }
  }
  int64_t nnz() const { return int64_t(idx.size()); }
  /// The transpose (cols x rows), columns ascending in every row.
  Csr transpose() const;
};

/// Strided view of per-vertex features: row r, frame b, channel c at
/// data[r * row_stride + b * frame_stride + c].
template <typename T>
struct FeatureView {
  T* data = nullptr;
  int64_t row_stride = 0, frame_stride = 0;
};

/// y(r, b, :C) = (accumulate ? y(r, b, :) : 0) + alpha * sum_j S(r, j) x(j, b, :C),
/// for r < S.rows, b < batch. x and y must not overlap. Single-threaded (the MGCN
/// parallelises over frames).
template <typename T>
void csr_spmm(const Csr<T>& S, int batch, int channels, FeatureView<const T> x, FeatureView<T> y, T alpha,
              bool accumulate);

/// in (N, B, C) -> out (M, B, C) = S in, S (M x N).
template <typename T>
void graph_pool_forward(const Csr<T>& S, int batch, int channels, const T* in, T* out);

/// dout (M, B, C); ADDS S^T dout into din (N, B, C). St is S.transpose().
template <typename T>
void graph_pool_backward(const Csr<T>& St, int batch, int channels, const T* dout, T* din);

}  // namespace gdpnet::layers
