#include "gdpnet/layers/cheb_conv.h"

namespace gdpnet::layers {

namespace {
/// View of T_k inside col (N, B, K, C_in).
template <typename T>
FeatureView<T> slice(const ChebConvShape& s, T* col, int k) {
  return {col + int64_t(k) * s.c_in, int64_t(s.batch) * s.order * s.c_in, int64_t(s.order) * s.c_in};
}
template <typename T>
FeatureView<const T> cslice(const ChebConvShape& s, const T* col, int k) {
  const FeatureView<T> v = slice(s, const_cast<T*>(col), k);
  return {v.data, v.row_stride, v.frame_stride};
}
/// dst(k_dst) += a * src(k_src) element-wise over (N, B, C_in) slices of one col buffer.
template <typename T>
void axpy_slices(const ChebConvShape& s, T a, const T* src, FeatureView<T> dst) {
  const int64_t rows = int64_t(s.vertices) * s.batch, kc = int64_t(s.order) * s.c_in;
  for (int64_t r = 0; r < rows; ++r)
    for (int c = 0; c < s.c_in; ++c) dst.data[r * kc + c] += a * src[r * kc + c];
}
}  // namespace

template <typename T>
void cheb_basis(const ChebConvShape& s, const Csr<T>& L, const T* x, T* col, T* scratch) {
  const int64_t rows = int64_t(s.vertices) * s.batch, kc = int64_t(s.order) * s.c_in;
  if (scratch && s.c_in < 8 && s.order > 1) {
    // T_k as contiguous (N, B*C_in) blocks of scratch: every sparse row is one run.
    const int64_t blk = rows * s.c_in, run = int64_t(s.batch) * s.c_in;
    auto view = [&](int k) { return FeatureView<T>{scratch + k * blk, run, run}; };
    auto cview = [&](int k) { return FeatureView<const T>{scratch + k * blk, run, run}; };
    std::copy(x, x + blk, scratch);
    csr_spmm<T>(L, 1, int(run), cview(0), view(1), T(1), false);
    for (int k = 2; k < s.order; ++k) {
      csr_spmm<T>(L, 1, int(run), cview(k - 1), view(k), T(2), false);
      T* tk = scratch + k * blk;
      const T* tk2 = scratch + (k - 2) * blk;
      for (int64_t i = 0; i < blk; ++i) tk[i] -= tk2[i];
    }
    for (int64_t r = 0; r < rows; ++r)
      for (int k = 0; k < s.order; ++k)
        for (int c = 0; c < s.c_in; ++c) col[r * kc + k * s.c_in + c] = scratch[k * blk + r * s.c_in + c];
    return;
  }
  for (int64_t r = 0; r < rows; ++r)  // T_0 = x
    for (int c = 0; c < s.c_in; ++c) col[r * kc + c] = x[r * s.c_in + c];
  if (s.order > 1) csr_spmm<T>(L, s.batch, s.c_in, cslice(s, col, 0), slice(s, col, 1), T(1), false);
  for (int k = 2; k < s.order; ++k) {  // T_k = 2 L T_{k-1} - T_{k-2}
    csr_spmm<T>(L, s.batch, s.c_in, cslice(s, col, k - 1), slice(s, col, k), T(2), false);
    axpy_slices<T>(s, T(-1), col + int64_t(k - 2) * s.c_in, slice(s, col, k));
  }
}

namespace {
template <typename T>
using StridedC = Eigen::Map<const MatR<T>, 0, Eigen::OuterStride<>>;
}

template <typename T>
void cheb_filter(const ChebConvShape& s, const T* col, int col_order, const T* w, const T* bias, T* out) {
  const int64_t rows = int64_t(s.vertices) * s.batch, kc = int64_t(s.order) * s.c_in;
  MapR<T> O(out, rows, s.c_out);
  O.noalias() = StridedC<T>(col, rows, kc, Eigen::OuterStride<>(int64_t(col_order) * s.c_in)) *
                CMapR<T>(w, kc, s.c_out);
  if (bias) O.rowwise() += CMapV<T>(bias, s.c_out).transpose();
}

template <typename T>
void cheb_filter_backward(const ChebConvShape& s, const T* dout, const T* col, int col_order, T* dw, T* dbias) {
  const int64_t rows = int64_t(s.vertices) * s.batch, kc = int64_t(s.order) * s.c_in;
  CMapR<T> dO(dout, rows, s.c_out);
  MapR<T>(dw, kc, s.c_out).noalias() +=
      StridedC<T>(col, rows, kc, Eigen::OuterStride<>(int64_t(col_order) * s.c_in)).transpose() * dO;
  if (dbias) MapV<T>(dbias, s.c_out) += dO.colwise().sum().transpose();
}

template <typename T>
void cheb_conv_forward(const ChebConvShape& s, const Csr<T>& L, const T* x, const T* w, const T* bias,
                       T* col, T* out) {
  cheb_basis(s, L, x, col);
  cheb_filter(s, col, s.order, w, bias, out);
}

template <typename T>
void cheb_conv_backward(const ChebConvShape& s, const Csr<T>& L, const T* dout, const T* col, const T* w,
                        T* dcol, T* din, T* dw, T* dbias) {
  const int64_t rows = int64_t(s.vertices) * s.batch, kc = int64_t(s.order) * s.c_in;
  cheb_filter_backward(s, dout, col, s.order, dw, dbias);
  if (!din) return;
  CMapR<T> dO(dout, rows, s.c_out);
  MapR<T>(dcol, rows, kc).noalias() = dO * CMapR<T>(w, kc, s.c_out).transpose();
  for (int k = s.order - 1; k >= 2; --k) {  // reverse of T_k = 2 L T_{k-1} - T_{k-2}
    csr_spmm<T>(L, s.batch, s.c_in, cslice(s, dcol, k), slice(s, dcol, k - 1), T(2), true);
    axpy_slices<T>(s, T(-1), dcol + int64_t(k) * s.c_in, slice(s, dcol, k - 2));
  }
  if (s.order > 1) csr_spmm<T>(L, s.batch, s.c_in, cslice(s, dcol, 1), slice(s, dcol, 0), T(1), true);
  for (int64_t r = 0; r < rows; ++r)
    for (int c = 0; c < s.c_in; ++c) din[r * s.c_in + c] += dcol[r * kc + c];
}

#define GDPNET_CHEB_INSTANTIATE(T)                                                                   \
  template void cheb_basis<T>(const ChebConvShape&, const Csr<T>&, const T*, T*, T*);                   \
  template void cheb_filter<T>(const ChebConvShape&, const T*, int, const T*, const T*, T*);             \
  template void cheb_filter_backward<T>(const ChebConvShape&, const T*, const T*, int, T*, T*);
GDPNET_CHEB_INSTANTIATE(float)
GDPNET_CHEB_INSTANTIATE(double)
#undef GDPNET_CHEB_INSTANTIATE
template void cheb_conv_forward<float>(const ChebConvShape&, const Csr<float>&, const float*, const float*,
                                       const float*, float*, float*);
template void cheb_conv_forward<double>(const ChebConvShape&, const Csr<double>&, const double*, const double*,
                                        const double*, double*, double*);
template void cheb_conv_backward<float>(const ChebConvShape&, const Csr<float>&, const float*, const float*,
                                        const float*, float*, float*, float*, float*);
template void cheb_conv_backward<double>(const ChebConvShape&, const Csr<double>&, const double*, const double*,
                                         const double*, double*, double*, double*, double*);

}  // namespace gdpnet::layers
