// Fully connected layer: out (B, O) = in (B, I) * w^T + bias, w stored (O, I) row-major.
#pragma once

#include "gdpnet/common.h"

namespace gdpnet::layers {

/// in (B, I), w (O, I), bias (O) or null -> out (B, O).
template <typename T>
void linear_forward(int batch, int in_dim, int out_dim, const T* in, const T* w, const T* bias,
                    T* out);

/// dout (B, O). ADDS into dw (O, I), dbias (O, if not null) and din (B, I, if not null).
template <typename T>
void linear_backward(int batch, int in_dim, int out_dim, const T* dout, const T* in, const T* w,
                     T* din, T* dw, T* dbias);

}  // namespace gdpnet::layers
