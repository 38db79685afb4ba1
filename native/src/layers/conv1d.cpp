#include "gdpnet/layers/conv1d.h"

#include <cstring>

namespace gdpnet::layers {

namespace {
// col (B*T_out, 3*C_in): row (b, t) = in[b, 2t-1 .. 2t+1, :], zeros outside the sequence.
template <typename T>
void im2col(const Conv1dShape& s, const T* in, T* col) {
  const int to = s.t_out(), c = s.c_in;
  for (int b = 0; b < s.batch; ++b) {
    const T* src = in + int64_t(b) * s.t_in * c;
    for (int t = 0; t < to; ++t) {
      T* dst = col + (int64_t(b) * to + t) * 3 * c;
      for (int k = 0; k < 3; ++k) {
        const int ti = 2 * t - 1 + k;
        if (ti < 0 || ti >= s.t_in)
          std::memset(dst + k * c, 0, sizeof(T) * c);
        else
          std::memcpy(dst + k * c, src + int64_t(ti) * c, sizeof(T) * c);
      }
    }
  }
}

// Inverse of im2col: ADDS every col entry back into the input position it came from.
template <typename T>
void col2im_add(const Conv1dShape& s, const T* col, T* din) {
  const int to = s.t_out(), c = s.c_in;
  for (int b = 0; b < s.batch; ++b) {
    T* dst = din + int64_t(b) * s.t_in * c;
    for (int t = 0; t < to; ++t) {
      const T* src = col + (int64_t(b) * to + t) * 3 * c;
      for (int k = 0; k < 3; ++k) {
        const int ti = 2 * t - 1 + k;
        if (ti < 0 || ti >= s.t_in) continue;
        T* d = dst + int64_t(ti) * c;
        const T* v = src + k * c;
        for (int j = 0; j < c; ++j) d[j] += v[j];
      }
    }
  }
}
}  // namespace

template <typename T>
void conv1d_forward(const Conv1dShape& s, const T* in, const T* w, const T* bias, T* col, T* out) {
  const int64_t rows = int64_t(s.batch) * s.t_out();
  im2col(s, in, col);
  CMapR<T> C(col, rows, 3 * s.c_in);
  CMapR<T> W(w, s.c_out, 3 * s.c_in);
  MapR<T> O(out, rows, s.c_out);
  O.noalias() = C * W.transpose();                      // (rows, C_out)
  O.rowwise() += CMapV<T>(bias, s.c_out).transpose();
}

template <typename T>
void conv1d_backward(const Conv1dShape& s, const T* dout, const T* col, const T* w, T* dcol,
                     T* din, T* dw, T* dbias) {
  const int64_t rows = int64_t(s.batch) * s.t_out();
  CMapR<T> dO(dout, rows, s.c_out);
  CMapR<T> C(col, rows, 3 * s.c_in);
  MapR<T>(dw, s.c_out, 3 * s.c_in).noalias() += dO.transpose() * C;  // (C_out, 3 C_in)
  MapV<T>(dbias, s.c_out) += dO.colwise().sum().transpose();
  if (din) {
    MapR<T> dC(dcol, rows, 3 * s.c_in);
    dC.noalias() = dO * CMapR<T>(w, s.c_out, 3 * s.c_in);            // (rows, 3 C_in)
    col2im_add(s, dcol, din);
  }
}

template void conv1d_forward<float>(const Conv1dShape&, const float*, const float*, const float*,
                                    float*, float*);
template void conv1d_forward<double>(const Conv1dShape&, const double*, const double*,
                                     const double*, double*, double*);
template void conv1d_backward<float>(const Conv1dShape&, const float*, const float*, const float*,
                                     float*, float*, float*, float*);
template void conv1d_backward<double>(const Conv1dShape&, const double*, const double*,
                                      const double*, double*, double*, double*, double*);

}  // namespace gdpnet::layers
