// Huber constraint between the audio latent r and the geometry latent r_hat:
//   L = 1 / (B L) * sum_{b, j} huber(r_bj - rhat_bj),
//   huber(d) = d^2 / 2 if |d| <= xi, xi (|d| - xi / 2) otherwise.
#pragma once

namespace gdpnet::layers {

/// r, rhat (B, L). Returns L; when dr is not null ADDS scale * dL/dr into it.
template <typename T>
double huber_forward_backward(int batch, int dim, const T* r, const T* rhat, double xi,
                              double scale, T* dr);

}  // namespace gdpnet::layers
