#include "gdpnet/layers/activations.h"

#include <cmath>

namespace gdpnet::layers {

template <typename T>
void activation_forward(Activation a, int64_t n, T* x) {
  switch (a) {
    case Activation::ReLU:
      for (int64_t i = 0; i < n; ++i) x[i] = x[i] > T(0) ? x[i] : T(0);
      break;
    case Activation::Tanh:
      for (int64_t i = 0; i < n; ++i) x[i] = std::tanh(x[i]);
      break;
    case Activation::Sigmoid:
      for (int64_t i = 0; i < n; ++i) x[i] = T(1) / (T(1) + std::exp(-x[i]));
      break;
  }
}

template <typename T>
void activation_backward(Activation a, int64_t n, const T* y, T* d) {
  switch (a) {
    case Activation::ReLU:
      for (int64_t i = 0; i < n; ++i) d[i] = y[i] > T(0) ? d[i] : T(0);
      break;
    case Activation::Tanh:
      for (int64_t i = 0; i < n; ++i) d[i] *= T(1) - y[i] * y[i];
      break;
    case Activation::Sigmoid:
      for (int64_t i = 0; i < n; ++i) d[i] *= y[i] * (T(1) - y[i]);
      break;
  }
}

template void activation_forward<float>(Activation, int64_t, float*);
template void activation_forward<double>(Activation, int64_t, double*);
template void activation_backward<float>(Activation, int64_t, const float*, float*);
template void activation_backward<double>(Activation, int64_t, const double*, double*);

}  // namespace gdpnet::layers
