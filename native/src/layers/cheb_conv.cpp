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
void cheb_conv_forward(const ChebConvShape& s, const Csr<T>& L, const T* x, const T* w, const T* bias,
                       T* col, T* out) {
  const int64_t rows = int64_t(s.vertices) * s.batch, kc = int64_t(s.order) * s.c_in;
  for (int64_t r = 0; r < rows; ++r)  // T_0 = x
    for (int c = 0; c < s.c_in; ++c) col[r * kc + c] = x[r * s.c_in + c];
  if (s.order > 1) csr_spmm<T>(L, s.batch, s.c_in, cslice(s, col, 0), slice(s, col, 1), T(1), false);
  for (int k = 2; k < s.order; ++k) {  // T_k = 2 L T_{k-1} - T_{k-2}
    csr_spmm<T>(L, s.batch, s.c_in, cslice(s, col, k - 1), slice(s, col, k), T(2), false);
    axpy_slices<T>(s, T(-1), col + int64_t(k - 2) * s.c_in, slice(s, col, k));
  }
  MapR<T> O(out, rows, s.c_out);
  O.noalias() = CMapR<T>(col, rows, kc) * CMapR<T>(w, kc, s.c_out);
  if (bias) O.rowwise() += CMapV<T>(bias, s.c_out).transpose();
}

template <typename T>
void cheb_conv_backward(const ChebConvShape& s, const Csr<T>& L, const T* dout, const T* col, const T* w,
                        T* dcol, T* din, T* dw, T* dbias) {
  const int64_t rows = int64_t(s.vertices) * s.batch, kc = int64_t(s.order) * s.c_in;
  CMapR<T> dO(dout, rows, s.c_out);
  MapR<T>(dw, kc, s.c_out).noalias() += CMapR<T>(col, rows, kc).transpose() * dO;
  if (dbias) MapV<T>(dbias, s.c_out) += dO.colwise().sum().transpose();
  if (!din) return;
  MapR<T>(dcol, rows, kc).noalias() = dO * CMapR<T>(w, kc, s.c_out).transpose();
  for (int k = s.order - 1; k >= 2; --k) {  // reverse of T_k = 2 L T_{k-1} - T_{k-2}
    csr_spmm<T>(L, s.batch, s.c_in, cslice(s, dcol, k), slice(s, dcol, k - 1), T(2), true);
    axpy_slices<T>(s, T(-1), dcol + int64_t(k) * s.c_in, slice(s, dcol, k - 2));
  }
  if (s.order > 1) csr_spmm<T>(L, s.batch, s.c_in, cslice(s, dcol, 1), slice(s, dcol, 0), T(1), true);
  for (int64_t r = 0; r < rows; ++r)
    for (int c = 0; c < s.c_in; ++c) din[r * s.c_in + c] += dcol[r * kc + c];
}

template void cheb_conv_forward<float>(const ChebConvShape&, const Csr<float>&, const float*, const float*,
                                       const float*, float*, float*);
template void cheb_conv_forward<double>(const ChebConvShape&, const Csr<double>&, const double*, const double*,
                                        const double*, double*, double*);
template void cheb_conv_backward<float>(const ChebConvShape&, const Csr<float>&, const float*, const float*,
                                        const float*, float*, float*, float*, float*);
template void cheb_conv_backward<double>(const ChebConvShape&, const Csr<double>&, const double*, const double*,
                                         const double*, double*, double*, double*, double*);

}  // namespace gdpnet::layers
