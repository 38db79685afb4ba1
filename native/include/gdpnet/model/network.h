// The GDPnet network (docs/spec.md §2): parameter layout, forward and backward passes
// and the training loss, templated on the scalar (float for use, double for gradient
// checks).
//
//   x0 (B,16,D+S) = [ (features - mean) / std , style tiled over time ]
//   encoder l = 0..3:  in_l = dense ? [pool(x_0), .., pool(x_{l-1}), x_l] : x_l   (B, T_l, Cin_l)
//                      x_{l+1} = relu(conv_l(in_l))                             (B, T_l/2, F_l)
//   z  = [flatten(x_4), style]                       (B, F_3 + S)
//   r  = tanh(W_fc z + b)                            (B, 64)   latent, constrained to r_hat
//   h1 = tanh(W_1 r + b)                             (B, 128)
//   h2 = tanh(W_2 h1 + b)                            (B, 50)
//   c  = attention ? h2 * sigmoid(W_a2 relu(W_a1 h2 + b) + b) : h2     (B, 50)
//   y  = template + b_out + W_out c                  (B, 3N)   W_out (3N, 50) = PCA basis
#pragma once

#include "gdpnet/common.h"
#include "gdpnet/model/config.h"

#include <string>
#include <vector>

namespace gdpnet {

/// One parameter tensor inside the flat parameter buffer.
struct ParamInfo {
  std::string name;            ///< tensor name in model files, e.g. "enc.conv0.weight"
  std::vector<int64_t> shape;  ///< e.g. {32, 3, 37}
  int64_t offset = 0;          ///< first element in the flat buffer (a multiple of 16)
  int64_t size = 0;            ///< number of elements
};

/// Where every parameter lives in one flat buffer (llm.c style: parameters, gradients
/// and Adam moments all share this layout).
class ParamLayout {
 public:
  enum Index {
    kConvW0, kConvB0, kConvW1, kConvB1, kConvW2, kConvB2, kConvW3, kConvB3,
    kFcW, kFcB, kDec1W, kDec1B, kDec2W, kDec2B,
    kAtt1W, kAtt1B, kAtt2W, kAtt2B,  // present only with attention (size 0 otherwise)
    kOutW, kOutB,
    kCount
  };
  explicit ParamLayout(const ModelConfig& config);
  const ParamInfo& operator[](int i) const { return info_[size_t(i)]; }
  int64_t total() const { return total_; }
  /// The tensors that exist for this config (attention tensors skipped without attention).
  std::vector<int> present() const;
  /// Input channels of conv l (dense: all earlier maps concatenated).
  int conv_in(int l) const { return conv_in_[size_t(l)]; }
  /// Time length entering conv l (16, 8, 4, 2).
  int conv_t(int l) const { return conv_t_[size_t(l)]; }
  /// Size of z = flatten(x_4) + S.
  int flat_dim() const { return flat_dim_; }

 private:
  std::vector<ParamInfo> info_;
  std::vector<int> conv_in_, conv_t_;
  int flat_dim_ = 0;
  int64_t total_ = 0;
};

/// Per-feature input normalisation, stored in the model: x' = (x - mean) / std.
struct FeatureNorm {
  std::vector<float> mean, std;  ///< (D) each
};

/// Everything the backward pass needs from the forward pass, for a batch of B frames.
template <typename T>
struct Activations {
  int batch = 0;
  AVec<T> x[5];    ///< x_0 (B,16,C0), x_{l+1} (B,T_l/2,F_l) after relu
  AVec<T> in[4];   ///< dense concatenations (B,T_l,Cin_l); unused without dense
  AVec<T> col[4];  ///< im2col buffers of each conv
  AVec<T> z, r, h1, h2, att_z, att_a, c;
  // gradient scratch
  AVec<T> dx[5], din[4], dcol, dz, dr, dh1, dh2, dc, dscratch;
  void resize(const ModelConfig& cfg, const ParamLayout& layout, int batch);
};

/// Options of the training loss L = L_r + lambda1 L_c + lambda2 L_v.
struct LossOptions {
  Constraint constraint = Constraint::None;
  double lambda1 = 0.1, lambda2 = 10.0, huber_xi = 1.0;
  /// (3N) weight of each output element in L_r and L_v, or null for all ones.
  const float* element_weight = nullptr;
  /// HSIC bandwidths; <= 0 means the median heuristic of the batch (used in training).
  /// Gradient checks fix them, since the median moves under finite differences.
  double sigma_r = 0.0, sigma_rhat = 0.0;
};

/// Loss terms of one batch (unweighted) and the total.
struct LossTerms {
  double total = 0, position = 0, velocity = 0, constraint = 0;
};

/// A training batch of P pairs = 2P frames (rows 0..P-1 previous, P..2P-1 current).
template <typename T>
struct Batch {
  int pairs = 0;
  const T* features = nullptr;  ///< (2P, W, D) raw features
  const T* style = nullptr;     ///< (2P, S) one-hot or mixed identity weights
  T* residual = nullptr;        ///< (2P, 3N): template - y on entry, overwritten (scratch)
  const T* rhat = nullptr;      ///< (2P, latent) geometry latents, or null without a constraint
};

/// The network's maths on a flat parameter buffer; holds no weights itself.
template <typename T>
class Network {
 public:
  explicit Network(const ModelConfig& config);
  const ModelConfig& config() const { return cfg_; }
  const ParamLayout& layout() const { return layout_; }

  /// Glorot-uniform weights (optim/init.h), zero biases, from `seed`. The output layer is
  /// set to zero here (the trainer fills it with the PCA basis).
  void init_params(uint64_t seed, T* params) const;

  /// Encoder + decoder up to the 50 coefficients: features (B,W,D), style (B,S) ->
  /// act.c (B,50) and act.r (B,latent). act must be resized for at least B frames.
  void forward_coeffs(const T* params, const FeatureNorm& norm, int batch, const T* features,
                      const T* style, Activations<T>& act) const;

  /// Backward from dc (B,50) (and act.dr (B,latent), already holding dL/dr from the
  /// constraint) into grads (ADDED, same layout as params).
  void backward_coeffs(const T* params, int batch, const T* dc, Activations<T>& act,
                       T* grads) const;

  /// Full training loss of a batch and its gradient ADDED into grads.
  LossTerms loss_and_grad(const T* params, const FeatureNorm& norm, const Batch<T>& batch,
                          const LossOptions& opt, Activations<T>& act, T* grads) const;

 private:
  ModelConfig cfg_;
  ParamLayout layout_;
};

}  // namespace gdpnet
