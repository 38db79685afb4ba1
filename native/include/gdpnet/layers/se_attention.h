// Squeeze-excitation attention on a feature vector (SE-Net, as the paper's text describes):
//   z = relu(W1 h + b1)       W1 (C/2, C)
//   a = sigmoid(W2 z + b2)    W2 (C, C/2)
//   out = h * a               element-wise
#pragma once

namespace gdpnet::layers {

struct SeShape {
  int batch = 0, channels = 0, hidden = 0;  ///< B, C, C/2
};

/// h (B, C) -> out (B, C); keeps z (B, hidden) and a (B, C) for the backward pass.
template <typename T>
void se_forward(const SeShape& s, const T* h, const T* w1, const T* b1, const T* w2, const T* b2,
                T* z, T* a, T* out);

/// dout (B, C). ADDS into dh (B, C), dw1, db1, dw2, db2. scratch: B*(C + hidden) values.
template <typename T>
void se_backward(const SeShape& s, const T* dout, const T* h, const T* w1, const T* w2,
                 const T* z, const T* a, T* scratch, T* dh, T* dw1, T* db1, T* dw2, T* db2);

}  // namespace gdpnet::layers
