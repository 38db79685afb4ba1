#include "gdpnet/layers/graph_pool.h"

namespace gdpnet::layers {

template <typename T>
Csr<T> Csr<T>::transpose() const {
  Csr<T> t;
  t.rows = cols;
  t.cols = rows;
  t.ptr.assign(size_t(cols) + 1, 0);
  for (int j : idx) ++t.ptr[size_t(j) + 1];
  for (int c = 0; c < cols; ++c) t.ptr[size_t(c) + 1] += t.ptr[size_t(c)];
  t.idx.resize(idx.size());
  t.val.resize(val.size());
  std::vector<int> next(t.ptr.begin(), t.ptr.end() - 1);
  for (int r = 0; r < rows; ++r)  // rows ascending: every transposed row comes out sorted
    for (int p = ptr[size_t(r)]; p < ptr[size_t(r) + 1]; ++p) {
      const int q = next[size_t(idx[size_t(p)])]++;
      t.idx[size_t(q)] = r;
      t.val[size_t(q)] = val[size_t(p)];
    }
  return t;
}

template <typename T>
void csr_spmm(const Csr<T>& S, int batch, int channels, FeatureView<const T> x, FeatureView<T> y, T alpha,
              bool accumulate) {
  for (int r = 0; r < S.rows; ++r) {
    T* yr = y.data + int64_t(r) * y.row_stride;
    if (!accumulate)
      for (int b = 0; b < batch; ++b)
        for (int c = 0; c < channels; ++c) yr[b * y.frame_stride + c] = T(0);
    for (int p = S.ptr[size_t(r)]; p < S.ptr[size_t(r) + 1]; ++p) {
      const T v = alpha * S.val[size_t(p)];
      const T* xr = x.data + int64_t(S.idx[size_t(p)]) * x.row_stride;
      if (y.frame_stride == channels && x.frame_stride == channels) {  // contiguous rows
        const int n = batch * channels;
#pragma omp simd
        for (int i = 0; i < n; ++i) yr[i] += v * xr[i];
      } else {
        for (int b = 0; b < batch; ++b) {
          T* yb = yr + b * y.frame_stride;
          const T* xb = xr + b * x.frame_stride;
#pragma omp simd
          for (int c = 0; c < channels; ++c) yb[c] += v * xb[c];
        }
      }
    }
  }
}

template <typename T>
void graph_pool_forward(const Csr<T>& S, int batch, int channels, const T* in, T* out) {
  const int64_t row = int64_t(batch) * channels;
  csr_spmm<T>(S, batch, channels, {in, row, channels}, {out, row, channels}, T(1), false);
}

template <typename T>
void graph_pool_backward(const Csr<T>& St, int batch, int channels, const T* dout, T* din) {
  const int64_t row = int64_t(batch) * channels;
  csr_spmm<T>(St, batch, channels, {dout, row, channels}, {din, row, channels}, T(1), true);
}

#define GDPNET_POOL_INSTANTIATE(T)                                                                   \
  template struct Csr<T>;                                                                           \
  template void csr_spmm<T>(const Csr<T>&, int, int, FeatureView<const T>, FeatureView<T>, T, bool); \
  template void graph_pool_forward<T>(const Csr<T>&, int, int, const T*, T*);                        \
  template void graph_pool_backward<T>(const Csr<T>&, int, int, const T*, T*);
GDPNET_POOL_INSTANTIATE(float)
GDPNET_POOL_INSTANTIATE(double)
#undef GDPNET_POOL_INSTANTIATE

}  // namespace gdpnet::layers
