// Average pooling over time by an integer factor: the dense encoder's "Down Sample".
//   out[b, t, c] = mean_{j < f} in[b, f t + j, c],   (B, T, C) -> (B, T / f, C)
// The result can be written into a channel slice of a wider buffer (a dense
// concatenation): out_stride is the channel count of the destination rows and
// out_offset the first channel written. f = 1 is a plain copy.
#pragma once

namespace gdpnet::layers {

struct TimePoolShape {
  int batch = 0, t_in = 0, channels = 0, factor = 1;
  int t_out() const { return t_in / factor; }
};

/// in (B, T_in, C) -> out[:, :, offset:offset+C] of a (B, T_out, out_stride) buffer.
template <typename T>
void time_pool_forward(const TimePoolShape& s, const T* in, T* out, int out_stride, int out_offset);

/// ADDS into din (B, T_in, C) from dout[:, :, offset:offset+C] of a (B, T_out, out_stride) buffer.
template <typename T>
void time_pool_backward(const TimePoolShape& s, const T* dout, int out_stride, int out_offset,
                        T* din);

}  // namespace gdpnet::layers
