#include "gdpnet/layers/huber.h"

#include <cmath>
#include <cstdint>

namespace gdpnet::layers {

template <typename T>
double huber_forward_backward(int batch, int dim, const T* r, const T* rhat, double xi,
                              double scale, T* dr) {
  const int64_t n = int64_t(batch) * dim;
  const double inv = 1.0 / double(n);
  double sum = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double d = double(r[i]) - double(rhat[i]);
    const double ad = std::abs(d);
    double g;
    if (ad <= xi) {  // quadratic branch
      sum += 0.5 * d * d;
      g = d;
    } else {         // linear branch
      sum += xi * (ad - 0.5 * xi);
      g = d > 0 ? xi : -xi;
    }
    if (dr) dr[i] += T(scale * g * inv);
  }
  return sum * inv;
}

template double huber_forward_backward<float>(int, int, const float*, const float*, double, double,
                                              float*);
template double huber_forward_backward<double>(int, int, const double*, const double*, double,
                                               double, double*);

}  // namespace gdpnet::layers
