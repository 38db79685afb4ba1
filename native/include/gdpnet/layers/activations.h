// Element-wise activations, in place. The backward passes take the forward's OUTPUT y
// (cheaper than the input for all three) and turn dy into dx in place:
//   relu:    dx = dy * [y > 0]
//   tanh:    dx = dy * (1 - y^2)
//   sigmoid: dx = dy * y * (1 - y)
#pragma once

#include <cstdint>

namespace gdpnet::layers {

enum class Activation { ReLU, Tanh, Sigmoid };

/// x (n) -> f(x), in place.
template <typename T>
void activation_forward(Activation a, int64_t n, T* x);

/// y (n) the forward output; d (n): dy on entry, dx on return.
template <typename T>
void activation_backward(Activation a, int64_t n, const T* y, T* d);

}  // namespace gdpnet::layers
