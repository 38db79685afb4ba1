#include "gdpnet/layers/se_attention.h"

#include "gdpnet/layers/activations.h"
#include "gdpnet/layers/linear.h"

#include <cstdint>

namespace gdpnet::layers {

template <typename T>
void se_forward(const SeShape& s, const T* h, const T* w1, const T* b1, const T* w2, const T* b2,
                T* z, T* a, T* out) {
  const int64_t n = int64_t(s.batch) * s.channels;
  linear_forward(s.batch, s.channels, s.hidden, h, w1, b1, z);  // (B, C/2)
  activation_forward(Activation::ReLU, int64_t(s.batch) * s.hidden, z);
  linear_forward(s.batch, s.hidden, s.channels, z, w2, b2, a);  // (B, C)
  activation_forward(Activation::Sigmoid, n, a);
  for (int64_t i = 0; i < n; ++i) out[i] = h[i] * a[i];
}

template <typename T>
void se_backward(const SeShape& s, const T* dout, const T* h, const T* w1, const T* w2,
                 const T* z, const T* a, T* scratch, T* dh, T* dw1, T* db1, T* dw2, T* db2) {
  const int64_t n = int64_t(s.batch) * s.channels;
  T* da = scratch;      // (B, C)
  T* dz = scratch + n;  // (B, C/2)
  for (int64_t i = 0; i < n; ++i) {
    dh[i] += dout[i] * a[i];  // direct path of out = h * a
    da[i] = dout[i] * h[i];
  }
  activation_backward(Activation::Sigmoid, n, a, da);
  for (int64_t i = 0; i < int64_t(s.batch) * s.hidden; ++i) dz[i] = 0;
  linear_backward(s.batch, s.hidden, s.channels, da, z, w2, dz, dw2, db2);
  activation_backward(Activation::ReLU, int64_t(s.batch) * s.hidden, z, dz);
  linear_backward(s.batch, s.channels, s.hidden, dz, h, w1, dh, dw1, db1);  // gate path into dh
}

template void se_forward<float>(const SeShape&, const float*, const float*, const float*,
                                const float*, const float*, float*, float*, float*);
template void se_forward<double>(const SeShape&, const double*, const double*, const double*,
                                 const double*, const double*, double*, double*, double*);
template void se_backward<float>(const SeShape&, const float*, const float*, const float*,
                                 const float*, const float*, const float*, float*, float*, float*,
                                 float*, float*, float*);
template void se_backward<double>(const SeShape&, const double*, const double*, const double*,
                                  const double*, const double*, const double*, double*, double*,
                                  double*, double*, double*, double*);

}  // namespace gdpnet::layers
