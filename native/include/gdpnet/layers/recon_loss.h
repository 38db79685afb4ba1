// Position and velocity losses on a batch of P (previous, current) frame pairs.
//
// Rows 0..P-1 of the batch are the previous frames, rows P..2P-1 the current ones
// (pair p = rows p and P + p). With E = y_hat - y (2P, N, 3):
//   L_r = 1 / (2P N) * sum_rows sum_i ||E_row,i||^2
//   L_v = 1 / (P N)  * sum_p sum_i ||E_{P+p,i} - E_{p,i}||^2
// (VOCA's normalisation: mean over frames and vertices of squared distances.)
// With per-element weights w (M = 3N, the same for every frame), each squared element
// is multiplied by its weight: ||E_row,i||^2 becomes sum_k w_3i+k E_row,3i+k^2 (a weight
// per vertex repeated over x, y, z gives sum_i w_i ||E_row,i||^2). Null w = all ones.
#pragma once

#include <cstdint>

namespace gdpnet::layers {

struct ReconLoss {
  double position = 0.0;  ///< L_r
  double velocity = 0.0;  ///< L_v
};

/// e (2P, M) holds y_hat - y on entry (M = 3N) and dL/dy_hat on return, where
/// L = w_pos * L_r + w_vel * L_v. Returns both terms (without w_pos and w_vel; with the
/// element weights `weight` (M), or unit weights when null).
template <typename T>
ReconLoss recon_loss_forward_backward(int pairs, int64_t m, int num_vertices, double w_pos,
                                      double w_vel, T* e, const float* weight = nullptr);

}  // namespace gdpnet::layers
