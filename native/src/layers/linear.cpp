#include "gdpnet/layers/linear.h"

namespace gdpnet::layers {

template <typename T>
void linear_forward(int batch, int in_dim, int out_dim, const T* in, const T* w, const T* bias,
                    T* out) {
  MapR<T> O(out, batch, out_dim);
  O.noalias() = CMapR<T>(in, batch, in_dim) * CMapR<T>(w, out_dim, in_dim).transpose();
  if (bias) O.rowwise() += CMapV<T>(bias, out_dim).transpose();
}

template <typename T>
void linear_backward(int batch, int in_dim, int out_dim, const T* dout, const T* in, const T* w,
                     T* din, T* dw, T* dbias) {
  CMapR<T> dO(dout, batch, out_dim);
  MapR<T>(dw, out_dim, in_dim).noalias() += dO.transpose() * CMapR<T>(in, batch, in_dim);
  if (dbias) MapV<T>(dbias, out_dim) += dO.colwise().sum().transpose();
  if (din) MapR<T>(din, batch, in_dim).noalias() += dO * CMapR<T>(w, out_dim, in_dim);
}

template void linear_forward<float>(int, int, int, const float*, const float*, const float*, float*);
template void linear_forward<double>(int, int, int, const double*, const double*, const double*,
                                     double*);
template void linear_backward<float>(int, int, int, const float*, const float*, const float*,
                                     float*, float*, float*);
template void linear_backward<double>(int, int, int, const double*, const double*, const double*,
                                      double*, double*, double*);

}  // namespace gdpnet::layers
