#include "gdpnet/layers/hsic.h"

#include "gdpnet/common.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace gdpnet::layers {

namespace {
using MatD = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Squared distances D_ij = ||x_i - x_j||^2 of the rows of x (m, d), in double.
template <typename T>
MatD squared_distances(int m, int d, const T* x) {
  const MatD X = CMapR<T>(x, m, d).template cast<double>();
  const Eigen::VectorXd sq = X.rowwise().squaredNorm();
  MatD D = (-2.0 * X * X.transpose()).colwise() + sq;
  D.rowwise() += sq.transpose();
  for (int i = 0; i < m; ++i) {
    D(i, i) = 0;
    for (int j = 0; j < m; ++j) D(i, j) = std::max(D(i, j), 0.0);
  }
  return D;
}

// H K H for H = I - 11^T / m: subtract row and column means, add the grand mean.
MatD center(const MatD& k) {
  const Eigen::VectorXd rm = k.rowwise().mean();
  const Eigen::RowVectorXd cm = k.colwise().mean();
  const double g = k.mean();
  MatD c = k;
  c.colwise() -= rm;
  c.rowwise() -= cm;
  c.array() += g;
  return c;
}

double median_of_upper(const MatD& d2) {
  const int m = int(d2.rows());
  std::vector<double> v;
  v.reserve(size_t(m) * (m - 1) / 2);
  for (int i = 0; i < m; ++i)
    for (int j = i + 1; j < m; ++j) v.push_back(std::sqrt(d2(i, j)));
  if (v.empty()) return 1.0;
  auto mid = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), mid, v.end());
  return std::max(*mid, 1e-6);
}
}  // namespace

template <typename T>
double median_bandwidth(int m, int d, const T* x) {
  return median_of_upper(squared_distances(m, d, x));
}

template <typename T>
void gaussian_kernel(int m, int d, const T* x, double s, double* k) {
  const MatD d2 = squared_distances(m, d, x);
  Eigen::Map<MatD>(k, m, m) = (-d2.array() / (2.0 * s * s)).exp().matrix();
}

double hsic_value(int m, const double* k1, const double* k2) {
  const Eigen::Map<const MatD> K1(k1, m, m), K2(k2, m, m);
  // tr(K1 H K2 H) = sum_ij K1_ij (H K2 H)_ij since both are symmetric.
  return (K1.array() * center(K2).array()).sum() / (double(m - 1) * double(m - 1));
}

template <typename T>
double hsic_loss_forward_backward(int m, int d1, int d2, const T* r, const T* rhat, bool normalized,
                                  double s1, double s2, double scale, T* dr) {
  require(m >= 2, "HSIC needs a batch of at least 2 rows");
  const MatD D1 = squared_distances(m, d1, r);
  const MatD D2 = squared_distances(m, d2, rhat);
  if (s1 <= 0) s1 = median_of_upper(D1);
  if (s2 <= 0) s2 = median_of_upper(D2);
  const MatD K1 = (-D1.array() / (2.0 * s1 * s1)).exp().matrix();
  const MatD K2 = (-D2.array() / (2.0 * s2 * s2)).exp().matrix();
  const MatD C2 = center(K2);
  const double z = 1.0 / (double(m - 1) * double(m - 1));
  const double a = (K1.array() * C2.array()).sum() * z;  // HSIC(K1, K2)

  double loss;
  MatD g;  // dL/dK1 (symmetric)
  if (!normalized) {
    loss = -a;
    g = -z * C2;
  } else {
    const MatD C1 = center(K1);
    const double b = std::max((K1.array() * C1.array()).sum() * z, 1e-30);  // HSIC(K1, K1)
    const double c = std::max((K2.array() * C2.array()).sum() * z, 1e-30);  // HSIC(K2, K2)
    const double sbc = std::sqrt(b * c);
    loss = 1.0 - a / sbc;
    // d/dK1 of -a / sqrt(b c): -(dA)/sqrt(bc) + a/(2 sqrt(c) b^1.5) dB, dA = z C2, dB = 2 z C1.
    g = (-z / sbc) * C2 + (a * z / (std::sqrt(c) * b * std::sqrt(b))) * C1;
  }
  if (dr) {
    // dK1_ij/dr_i = -K1_ij (r_i - r_j) / s1^2 ; both (i,j) and (j,i) contribute.
    const MatD P = g.cwiseProduct(K1);
    const MatD R = CMapR<T>(r, m, d1).template cast<double>();
    const MatD grad = (-2.0 / (s1 * s1)) * (P.rowwise().sum().asDiagonal() * R - P * R);
    MapR<T>(dr, m, d1) += (scale * grad).template cast<T>();
  }
  return loss;
}

template double median_bandwidth<float>(int, int, const float*);
template double median_bandwidth<double>(int, int, const double*);
template void gaussian_kernel<float>(int, int, const float*, double, double*);
template void gaussian_kernel<double>(int, int, const double*, double, double*);
template double hsic_loss_forward_backward<float>(int, int, int, const float*, const float*, bool,
                                                  double, double, double, float*);
template double hsic_loss_forward_backward<double>(int, int, int, const double*, const double*,
                                                   bool, double, double, double, double*);

}  // namespace gdpnet::layers
