// Chebyshev spectral graph convolution (Defferrard et al. 2016, as in COMA):
//
//   T_0 = x,  T_1 = L~ x,  T_k = 2 L~ T_{k-1} - T_{k-2}            (k < K)
//   out[n, b, o] = bias[o] + sum_{k<K} sum_{c<C_in} T_k[n, b, c] * w[k * C_in + c, o]
//
// L~ (N x N) is the rescaled normalised Laplacian of the level (gdpnet/mesh_hierarchy.h),
// which must be SYMMETRIC: the backward pass applies L~ for L~^T.
// Layout: x (N, B, C_in) and out (N, B, C_out) vertex-major (see graph_pool.h);
// weight (K * C_in, C_out) row-major; the Chebyshev basis is kept for the backward pass
// as col (N, B, K, C_in), so that row (n, b) of col is the K*C_in inputs of one output
// row and the filter is one GEMM (N*B, K*C_in) x (K*C_in, C_out).
#pragma once

#include "gdpnet/layers/graph_pool.h"

namespace gdpnet::layers {

struct ChebConvShape {
  int vertices = 0;  ///< N
  int batch = 0;     ///< B
  int c_in = 0;      ///< C_in
  int c_out = 0;     ///< C_out
  int order = 1;     ///< K >= 1 (K = 1: a per-vertex linear layer)
  int64_t col_size() const { return int64_t(vertices) * batch * order * c_in; }
  int64_t in_size() const { return int64_t(vertices) * batch * c_in; }
  int64_t out_size() const { return int64_t(vertices) * batch * c_out; }
  int64_t weight_size() const { return int64_t(order) * c_in * c_out; }
};

/// The two halves of the forward pass, for callers that share one basis between
/// filters of different orders (the MGCN's encoder columns at level 0):
///   cheb_basis:  x (N, B, C_in) -> col (N, B, K, C_in) = T_0..T_{K-1}. With scratch
///                (col_size() values) and C_in < 8, the recursion runs on contiguous
///                (N, B*C_in) slices in scratch and is interleaved afterwards (faster).
///   cheb_filter: out (N, B, C_out) = bias + col[:, :, :K, :] w, where col's rows hold
///                col_order >= K blocks (leading K*C_in of every col_order*C_in values).
template <typename T>
void cheb_basis(const ChebConvShape& s, const Csr<T>& L, const T* x, T* col, T* scratch = nullptr);
template <typename T>
void cheb_filter(const ChebConvShape& s, const T* col, int col_order, const T* w, const T* bias, T* out);
/// Weight and bias part of the backward pass for cheb_filter: ADDS into dw, dbias.
template <typename T>
void cheb_filter_backward(const ChebConvShape& s, const T* dout, const T* col, int col_order, T* dw, T* dbias);

/// x (N, B, C_in), w (K*C_in, C_out), bias (C_out) or null -> out (N, B, C_out);
/// col (N, B, K, C_in) receives T_0..T_{K-1}.
template <typename T>
void cheb_conv_forward(const ChebConvShape& s, const Csr<T>& L, const T* x, const T* w, const T* bias,
                       T* col, T* out);

/// dout (N, B, C_out) and the forward's col: ADDS into dw (K*C_in, C_out), dbias (C_out,
/// if not null) and din (N, B, C_in, if not null). dcol is scratch of col_size().
template <typename T>
void cheb_conv_backward(const ChebConvShape& s, const Csr<T>& L, const T* dout, const T* col, const T* w,
                        T* dcol, T* din, T* dw, T* dbias);

}  // namespace gdpnet::layers
