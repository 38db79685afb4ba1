// 1-D convolution over time, kernel 3, stride 2, zero padding 1 on both sides.
//
//   out[b, t, o] = bias[o] + sum_{k=0..2} sum_c w[o, k, c] * in[b, 2t - 1 + k, c]
//
// with in[b, -1, :] = in[b, T_in, :] = 0, so T_out = ceil(T_in / 2) (16 -> 8 -> 4 -> 2 -> 1).
// Layout: activations (B, T, C) row-major; weight (C_out, 3, C_in) so that the
// im2col row of output t is the 3*C_in contiguous input values of rows 2t-1..2t+1.
#pragma once

#include "gdpnet/common.h"

namespace gdpnet::layers {

struct Conv1dShape {
  int batch = 0;  ///< B
  int t_in = 0;   ///< T_in
  int c_in = 0;   ///< C_in
  int c_out = 0;  ///< C_out
  int t_out() const { return (t_in + 1) / 2; }
  /// Floats in the im2col buffer: (B * T_out, 3 * C_in).
  int64_t col_size() const { return int64_t(batch) * t_out() * 3 * c_in; }
};

/// in (B, T_in, C_in), w (C_out, 3, C_in), bias (C_out) -> out (B, T_out, C_out).
/// col (B*T_out, 3*C_in) receives the im2col matrix, kept for the backward pass.
template <typename T>
void conv1d_forward(const Conv1dShape& s, const T* in, const T* w, const T* bias, T* col, T* out);

/// Given dout (B, T_out, C_out) and the forward's col, ADDS into dw (C_out, 3, C_in),
/// dbias (C_out) and, when din is not null, din (B, T_in, C_in). dcol is scratch of
/// col_size() floats.
template <typename T>
void conv1d_backward(const Conv1dShape& s, const T* dout, const T* col, const T* w, T* dcol,
                     T* din, T* dw, T* dbias);

}  // namespace gdpnet::layers
