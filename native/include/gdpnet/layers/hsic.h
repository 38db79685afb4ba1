// Hilbert-Schmidt independence criterion between two batches of vectors.
//
//   K1_ij = exp(-||r_i - r_j||^2 / (2 s1^2)),  K2_ij likewise on r_hat with s2,
//   HSIC(K1, K2) = tr(K1 H K2 H) / (m - 1)^2,  H = I - 1 1^T / m   (biased estimator)
//
// Bandwidths come from the median heuristic, s = median of the pairwise distances
// ||x_i - x_j|| over i < j, and are treated as constants (no gradient flows through
// them). As a loss the dependence is maximised:
//   plain:       L = -HSIC(K1, K2)
//   normalised:  L = 1 - HSIC(K1, K2) / sqrt(HSIC(K1, K1) HSIC(K2, K2))
#pragma once

namespace gdpnet::layers {

/// Median of the pairwise Euclidean distances of the rows of x (m, d); a floor of
/// 1e-6 keeps the kernel defined when all rows coincide.
template <typename T>
double median_bandwidth(int m, int d, const T* x);

/// Gaussian kernel matrix K (m, m) of the rows of x (m, d), bandwidth s.
template <typename T>
void gaussian_kernel(int m, int d, const T* x, double s, double* k);

/// HSIC(K1, K2) of two (m, m) kernel matrices (biased estimator).
double hsic_value(int m, const double* k1, const double* k2);

/// The constraint loss on r (m, d1) against r_hat (m, d2) with bandwidths s1, s2 (pass
/// s <= 0 to use the median heuristic). Returns L; when dr is not null ADDS
/// scale * dL/dr into it (r_hat gets no gradient).
template <typename T>
double hsic_loss_forward_backward(int m, int d1, int d2, const T* r, const T* rhat, bool normalized,
                                  double s1, double s2, double scale, T* dr);

}  // namespace gdpnet::layers
