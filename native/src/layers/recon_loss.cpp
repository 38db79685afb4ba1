#include "gdpnet/layers/recon_loss.h"

#include <vector>

namespace gdpnet::layers {

template <typename T>
ReconLoss recon_loss_forward_backward(int pairs, int64_t m, int num_vertices, double w_pos,
                                      double w_vel, T* e, const float* weight) {
  const double n = double(num_vertices);
  const T gp = T(2.0 * w_pos / (2.0 * pairs * n));  // d(w_pos L_r)/dE = gp * E
  const T gv = T(2.0 * w_vel / (pairs * n));        // d(w_vel L_v)/dV = gv * V
  // Partial sums per pair, added in a fixed order afterwards: the result does not
  // depend on how OpenMP splits the pairs.
  std::vector<double> pos(pairs), vel(pairs);
#pragma omp parallel for schedule(dynamic, 4) if (int64_t(pairs) * m > 65536)
  for (int p = 0; p < pairs; ++p) {
    T* ep = e + int64_t(p) * m;            // previous frame (P, M)
    T* ec = e + int64_t(pairs + p) * m;    // current frame
    // kLanes independent double accumulators, so that the compiler vectorises the sums
    // (one accumulator is a serial dependency chain); lanes are added in a fixed order.
    constexpr int kLanes = 16;
    double sp[kLanes] = {}, sv[kLanes] = {};
    auto element = [&](int64_t j, int l) {  // loss terms into lane l, gradient in place
      const T a = ep[j], c = ec[j], v = c - a;
      sp[l] += double(a) * a + double(c) * c;
      sv[l] += double(v) * v;
      ep[j] = gp * a - gv * v;
      ec[j] = gp * c + gv * v;
    };
    auto weighted = [&](int64_t j, int l) {  // the same with element j's weight
      const T a = ep[j], c = ec[j], v = c - a, w = T(weight[j]);
      sp[l] += double(w) * (double(a) * a + double(c) * c);
      sv[l] += double(w) * double(v) * v;
      ep[j] = w * (gp * a - gv * v);
      ec[j] = w * (gp * c + gv * v);
    };
    const int64_t body = m / kLanes * kLanes;
    if (weight) {
      for (int64_t j0 = 0; j0 < body; j0 += kLanes)
        for (int l = 0; l < kLanes; ++l) weighted(j0 + l, l);
      for (int64_t j = body; j < m; ++j) weighted(j, 0);
    } else {
      for (int64_t j0 = 0; j0 < body; j0 += kLanes)
        for (int l = 0; l < kLanes; ++l) element(j0 + l, l);
      for (int64_t j = body; j < m; ++j) element(j, 0);
    }
    double tp = 0, tv = 0;
    for (int l = 0; l < kLanes; ++l) {
      tp += sp[l];
      tv += sv[l];
    }
    pos[p] = tp;
    vel[p] = tv;
  }
  ReconLoss out;
  for (int p = 0; p < pairs; ++p) {
    out.position += pos[p];
    out.velocity += vel[p];
  }
  out.position /= 2.0 * pairs * n;
  out.velocity /= pairs * n;
  return out;
}

template ReconLoss recon_loss_forward_backward<float>(int, int64_t, int, double, double, float*,
                                                     const float*);
template ReconLoss recon_loss_forward_backward<double>(int, int64_t, int, double, double, double*,
                                                      const float*);

}  // namespace gdpnet::layers
