#include "gdpnet/layers/time_pool.h"

#include <cstdint>

namespace gdpnet::layers {

template <typename T>
void time_pool_forward(const TimePoolShape& s, const T* in, T* out, int out_stride, int out_offset) {
  const int to = s.t_out(), c = s.channels, f = s.factor;
  const T inv = T(1) / T(f);
  for (int b = 0; b < s.batch; ++b)
    for (int t = 0; t < to; ++t) {
      T* o = out + (int64_t(b) * to + t) * out_stride + out_offset;
      const T* i0 = in + (int64_t(b) * s.t_in + int64_t(t) * f) * c;
      for (int j = 0; j < c; ++j) {
        T acc = 0;
        for (int k = 0; k < f; ++k) acc += i0[int64_t(k) * c + j];
        o[j] = f == 1 ? acc : acc * inv;
      }
    }
}

template <typename T>
void time_pool_backward(const TimePoolShape& s, const T* dout, int out_stride, int out_offset,
                        T* din) {
  const int to = s.t_out(), c = s.channels, f = s.factor;
  const T inv = T(1) / T(f);
  for (int b = 0; b < s.batch; ++b)
    for (int t = 0; t < to; ++t) {
      const T* o = dout + (int64_t(b) * to + t) * out_stride + out_offset;
      T* i0 = din + (int64_t(b) * s.t_in + int64_t(t) * f) * c;
      for (int k = 0; k < f; ++k)
        for (int j = 0; j < c; ++j) i0[int64_t(k) * c + j] += f == 1 ? o[j] : o[j] * inv;
    }
}

template void time_pool_forward<float>(const TimePoolShape&, const float*, float*, int, int);
template void time_pool_forward<double>(const TimePoolShape&, const double*, double*, int, int);
template void time_pool_backward<float>(const TimePoolShape&, const float*, int, int, float*);
template void time_pool_backward<double>(const TimePoolShape&, const double*, int, int, double*);

}  // namespace gdpnet::layers
