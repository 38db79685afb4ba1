#include "gdpnet/model/network.h"

#include "gdpnet/layers/activations.h"
#include "gdpnet/layers/conv1d.h"
#include "gdpnet/layers/hsic.h"
#include "gdpnet/layers/huber.h"
#include "gdpnet/layers/linear.h"
#include "gdpnet/layers/recon_loss.h"
#include "gdpnet/layers/se_attention.h"
#include "gdpnet/layers/time_pool.h"
#include "gdpnet/model/parallel.h"
#include "gdpnet/optim/init.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace gdpnet {

using namespace layers;

ParamLayout::ParamLayout(const ModelConfig& c) : info_(kCount), conv_in_(4), conv_t_(4) {
  c.validate();
  const int c0 = c.input_channels();
  int t = c.window, dense_channels = c0;
  for (int l = 0; l < 4; ++l) {
    conv_t_[size_t(l)] = t;
    conv_in_[size_t(l)] = c.dense ? dense_channels : (l == 0 ? c0 : c.filters[size_t(l - 1)]);
    dense_channels += c.filters[size_t(l)];
    t = (t + 1) / 2;
  }
  flat_dim_ = t * c.filters[3] + c.num_identities;
  auto set = [&](int i, std::string name, std::vector<int64_t> shape) {
    ParamInfo& p = info_[size_t(i)];
    p.name = std::move(name);
    p.shape = std::move(shape);
    p.size = 1;
    for (auto d : p.shape) p.size *= d;
  };
  for (int l = 0; l < 4; ++l) {
    const std::string base = "enc.conv" + std::to_string(l);
    set(kConvW0 + 2 * l, base + ".weight", {c.filters[size_t(l)], 3, conv_in_[size_t(l)]});
    set(kConvB0 + 2 * l, base + ".bias", {c.filters[size_t(l)]});
  }
  set(kFcW, "enc.fc.weight", {c.latent, flat_dim_});
  set(kFcB, "enc.fc.bias", {c.latent});
  set(kDec1W, "dec.fc1.weight", {c.decoder_hidden, c.latent});
  set(kDec1B, "dec.fc1.bias", {c.decoder_hidden});
  set(kDec2W, "dec.fc2.weight", {c.num_coeffs, c.decoder_hidden});
  set(kDec2B, "dec.fc2.bias", {c.num_coeffs});
  const int ah = c.attention ? c.attention_hidden() : 0, ac = c.attention ? c.num_coeffs : 0;
  set(kAtt1W, "dec.att1.weight", {ah, ac});
  set(kAtt1B, "dec.att1.bias", {ah});
  set(kAtt2W, "dec.att2.weight", {ac, ah});
  set(kAtt2B, "dec.att2.bias", {ac});
  set(kOutW, "dec.out.weight", {3 * int64_t(c.num_vertices), c.num_coeffs});
  set(kOutB, "dec.out.bias", {3 * int64_t(c.num_vertices)});
  int64_t off = 0;
  for (auto& p : info_) {  // every tensor starts on a 64-byte boundary of an aligned buffer
    p.offset = off;
    off += (p.size + 15) / 16 * 16;
  }
  total_ = off;
}

std::vector<int> ParamLayout::present() const {
  std::vector<int> out;
  for (int i = 0; i < kCount; ++i)
    if (info_[size_t(i)].size > 0) out.push_back(i);
  return out;
}

template <typename T>
void Activations<T>::resize(const ModelConfig& cfg, const ParamLayout& L, int b) {
  if (b <= batch) return;
  batch = b;
  const size_t B = size_t(b);
  x[0].resize(B * size_t(cfg.window) * cfg.input_channels());
  dx[0].clear();
  size_t col_max = 0;
  for (int l = 0; l < 4; ++l) {
    const int t = L.conv_t(l), to = (t + 1) / 2, ci = L.conv_in(l), f = cfg.filters[size_t(l)];
    x[l + 1].resize(B * size_t(to) * f);
    dx[l + 1].resize(x[l + 1].size());
    in[l].resize(cfg.dense && l > 0 ? B * size_t(t) * ci : 0);
    din[l].resize(l > 0 ? B * size_t(t) * ci : 0);
    col[l].resize(B * size_t(to) * 3 * ci);
    col_max = std::max(col_max, col[l].size());
  }
  dcol.resize(col_max);
  z.resize(B * size_t(L.flat_dim()));
  dz.resize(z.size());
  r.resize(B * size_t(cfg.latent));
  dr.resize(r.size());
  h1.resize(B * size_t(cfg.decoder_hidden));
  dh1.resize(h1.size());
  h2.resize(B * size_t(cfg.num_coeffs));
  dh2.resize(h2.size());
  c.resize(h2.size());
  dc.resize(h2.size());
  att_z.resize(B * size_t(cfg.attention_hidden()));
  att_a.resize(h2.size());
  dscratch.resize(h2.size() + att_z.size());
}

template <typename T>
Network<T>::Network(const ModelConfig& config) : cfg_(config), layout_(config) {}

template <typename T>
void Network<T>::init_params(uint64_t seed, T* params) const {
  optim::UniformSource uniform(seed);
  std::fill(params, params + layout_.total(), T(0));
  for (int i : layout_.present()) {
    const ParamInfo& p = layout_[i];
    if (p.shape.size() < 2 || i == ParamLayout::kOutW) continue;  // biases and PCA layer: zero
    // Glorot uniform: fan_in = prod(shape[1:]), fan_out = shape[0] * kernel.
    const double fan_in = double(p.size / p.shape[0]);
    const double kernel = p.shape.size() == 3 ? double(p.shape[1]) : 1.0;
    const double fan_out = double(p.shape[0]) * kernel;
    optim::glorot_uniform(uniform, fan_in, fan_out, p.size, params + p.offset);
  }
}

template <typename T>
void Network<T>::forward_coeffs(const T* P, const FeatureNorm& norm, int B, const T* features,
                                const T* style, Activations<T>& a) const {
  const ModelConfig& c = cfg_;
  const ParamLayout& L = layout_;
  const int W = c.window, D = c.feature_dim, S = c.num_identities, C0 = c.input_channels();
  auto p = [&](int i) { return P + L[i].offset; };
  // x0: normalised features and the tiled style.  (B, W, D+S)
  T* x0 = a.x[0].data();
  for (int b = 0; b < B; ++b)
    for (int t = 0; t < W; ++t) {
      const T* f = features + (int64_t(b) * W + t) * D;
      T* o = x0 + (int64_t(b) * W + t) * C0;
      for (int d = 0; d < D; ++d) o[d] = (f[d] - T(norm.mean[size_t(d)])) / T(norm.std[size_t(d)]);
      for (int s = 0; s < S; ++s) o[D + s] = style[int64_t(b) * S + s];
    }
  for (int l = 0; l < 4; ++l) {
    const int t = L.conv_t(l), ci = L.conv_in(l);
    const T* input = a.x[l].data();
    if (c.dense && l > 0) {  // [pool(x_0), ..., pool(x_{l-1}), x_l] at length t  (B, t, ci)
      int off = 0;
      for (int j = 0; j <= l; ++j) {
        const int cj = j == 0 ? C0 : c.filters[size_t(j - 1)];
        time_pool_forward(TimePoolShape{B, t << (l - j), cj, 1 << (l - j)}, a.x[j].data(),
                          a.in[l].data(), ci, off);
        off += cj;
      }
      input = a.in[l].data();
    }
    const Conv1dShape s{B, t, ci, c.filters[size_t(l)]};
    conv1d_forward(s, input, p(ParamLayout::kConvW0 + 2 * l), p(ParamLayout::kConvB0 + 2 * l),
                   a.col[l].data(), a.x[l + 1].data());
    activation_forward(Activation::ReLU, int64_t(B) * s.t_out() * s.c_out, a.x[l + 1].data());
  }
  // z = [flatten(x_4), style]  (B, flat)
  const int fd = L.flat_dim(), xf = fd - S;
  for (int b = 0; b < B; ++b) {
    std::memcpy(a.z.data() + int64_t(b) * fd, a.x[4].data() + int64_t(b) * xf, sizeof(T) * xf);
    std::memcpy(a.z.data() + int64_t(b) * fd + xf, style + int64_t(b) * S, sizeof(T) * S);
  }
  linear_forward(B, fd, c.latent, a.z.data(), p(ParamLayout::kFcW), p(ParamLayout::kFcB),
                 a.r.data());
  activation_forward(Activation::Tanh, int64_t(B) * c.latent, a.r.data());
  linear_forward(B, c.latent, c.decoder_hidden, a.r.data(), p(ParamLayout::kDec1W),
                 p(ParamLayout::kDec1B), a.h1.data());
  activation_forward(Activation::Tanh, int64_t(B) * c.decoder_hidden, a.h1.data());
  linear_forward(B, c.decoder_hidden, c.num_coeffs, a.h1.data(), p(ParamLayout::kDec2W),
                 p(ParamLayout::kDec2B), a.h2.data());
  activation_forward(Activation::Tanh, int64_t(B) * c.num_coeffs, a.h2.data());
  if (c.attention)
    se_forward(SeShape{B, c.num_coeffs, c.attention_hidden()}, a.h2.data(),
               p(ParamLayout::kAtt1W), p(ParamLayout::kAtt1B), p(ParamLayout::kAtt2W),
               p(ParamLayout::kAtt2B), a.att_z.data(), a.att_a.data(), a.c.data());
  else
    std::copy(a.h2.begin(), a.h2.begin() + int64_t(B) * c.num_coeffs, a.c.begin());
}

template <typename T>
void Network<T>::backward_coeffs(const T* P, int B, const T* dc, Activations<T>& a,
                                 T* G) const {
  const ModelConfig& c = cfg_;
  const ParamLayout& L = layout_;
  const int S = c.num_identities, C0 = c.input_channels();
  auto p = [&](int i) { return P + L[i].offset; };
  auto g = [&](int i) { return G + L[i].offset; };
  const int64_t nc = int64_t(B) * c.num_coeffs;
  // c -> h2
  if (c.attention) {
    std::fill(a.dh2.begin(), a.dh2.begin() + nc, T(0));
    se_backward(SeShape{B, c.num_coeffs, c.attention_hidden()}, dc, a.h2.data(),
                p(ParamLayout::kAtt1W), p(ParamLayout::kAtt2W), a.att_z.data(), a.att_a.data(),
                a.dscratch.data(), a.dh2.data(), g(ParamLayout::kAtt1W), g(ParamLayout::kAtt1B),
                g(ParamLayout::kAtt2W), g(ParamLayout::kAtt2B));
  } else {
    std::copy(dc, dc + nc, a.dh2.begin());
  }
  // h2 -> h1 -> r
  activation_backward(Activation::Tanh, nc, a.h2.data(), a.dh2.data());
  std::fill(a.dh1.begin(), a.dh1.begin() + int64_t(B) * c.decoder_hidden, T(0));
  linear_backward(B, c.decoder_hidden, c.num_coeffs, a.dh2.data(), a.h1.data(),
                  p(ParamLayout::kDec2W), a.dh1.data(), g(ParamLayout::kDec2W),
                  g(ParamLayout::kDec2B));
  activation_backward(Activation::Tanh, int64_t(B) * c.decoder_hidden, a.h1.data(), a.dh1.data());
  // a.dr holds the constraint's dL/dr already; the decoder's share is added here.
  linear_backward(B, c.latent, c.decoder_hidden, a.dh1.data(), a.r.data(), p(ParamLayout::kDec1W),
                  a.dr.data(), g(ParamLayout::kDec1W), g(ParamLayout::kDec1B));
  activation_backward(Activation::Tanh, int64_t(B) * c.latent, a.r.data(), a.dr.data());
  // r -> z -> x_4
  const int fd = L.flat_dim(), xf = fd - S;
  std::fill(a.dz.begin(), a.dz.begin() + int64_t(B) * fd, T(0));
  linear_backward(B, fd, c.latent, a.dr.data(), a.z.data(), p(ParamLayout::kFcW), a.dz.data(),
                  g(ParamLayout::kFcW), g(ParamLayout::kFcB));
  for (int l = 1; l <= 4; ++l) std::fill(a.dx[l].begin(), a.dx[l].end(), T(0));
  for (int b = 0; b < B; ++b)
    std::memcpy(a.dx[4].data() + int64_t(b) * xf, a.dz.data() + int64_t(b) * fd, sizeof(T) * xf);
  // encoder, last conv first; dx_l is complete once every layer >= l has been undone.
  for (int l = 3; l >= 0; --l) {
    const int t = L.conv_t(l), ci = L.conv_in(l);
    const Conv1dShape s{B, t, ci, c.filters[size_t(l)]};
    activation_backward(Activation::ReLU, int64_t(B) * s.t_out() * s.c_out, a.x[l + 1].data(),
                        a.dx[l + 1].data());
    T* din = nullptr;
    if (l > 0) {
      din = a.din[l].data();
      std::fill(a.din[l].begin(), a.din[l].begin() + int64_t(B) * t * ci, T(0));
    }
    conv1d_backward(s, a.dx[l + 1].data(), a.col[l].data(), p(ParamLayout::kConvW0 + 2 * l),
                    a.dcol.data(), din, g(ParamLayout::kConvW0 + 2 * l),
                    g(ParamLayout::kConvB0 + 2 * l));
    if (l == 0) break;
    if (c.dense) {  // split the concatenation's gradient back to x_1..x_l (x_0 is input)
      int off = C0;
      for (int j = 1; j <= l; ++j) {
        const int cj = c.filters[size_t(j - 1)];
        time_pool_backward(TimePoolShape{B, t << (l - j), cj, 1 << (l - j)}, din, ci, off,
                           a.dx[j].data());
        off += cj;
      }
    } else {
      for (int64_t i = 0; i < int64_t(B) * t * ci; ++i) a.dx[l][size_t(i)] += din[i];
    }
  }
}

template <typename T>
LossTerms Network<T>::loss_and_grad(const T* P, const FeatureNorm& norm, const Batch<T>& bt,
                                    const LossOptions& opt, Activations<T>& a, T* G) const {
  const ModelConfig& c = cfg_;
  const ParamLayout& L = layout_;
  const int B = 2 * bt.pairs, K = c.num_coeffs;
  const int64_t M = 3 * int64_t(c.num_vertices);
  a.resize(c, L, B);
  forward_coeffs(P, norm, B, bt.features, bt.style, a);

  // Output layer fused with the residual: E = (template - y) + b + C W^T   (B, 3N)
  CMapR<T> Wout(P + L[ParamLayout::kOutW].offset, M, K);
  gemm_abt_add(B, M, K, a.c.data(), Wout.data(), bt.residual, P + L[ParamLayout::kOutB].offset);

  LossTerms out;
  const ReconLoss rl = recon_loss_forward_backward(bt.pairs, M, c.num_vertices, 1.0, opt.lambda2,
                                                   bt.residual, opt.element_weight);  // E := dL/dy_hat
  out.position = rl.position;
  out.velocity = rl.velocity;

  // Output layer backward: dW += E^T C, db += colsum(E), dC = E W.
  gemm_atb_add(B, M, K, bt.residual, a.c.data(), G + L[ParamLayout::kOutW].offset);
  colsum_add(B, M, bt.residual, G + L[ParamLayout::kOutB].offset);
  gemm_ab(B, M, K, bt.residual, Wout.data(), a.dc.data());

  // Constraint on the latent.
  std::fill(a.dr.begin(), a.dr.begin() + int64_t(B) * c.latent, T(0));
  switch (opt.constraint) {
    case Constraint::None:
      break;
    case Constraint::Huber:
      require(bt.rhat != nullptr, "the Huber constraint needs r_hat for every training frame");
      out.constraint = huber_forward_backward(B, c.latent, a.r.data(), bt.rhat, opt.huber_xi,
                                              opt.lambda1, a.dr.data());
      break;
    case Constraint::HSIC:
    case Constraint::NormalizedHSIC:
      require(bt.rhat != nullptr, "the HSIC constraint needs r_hat for every training frame");
      out.constraint = hsic_loss_forward_backward(
          B, c.latent, c.latent, a.r.data(), bt.rhat, opt.constraint == Constraint::NormalizedHSIC,
          opt.sigma_r, opt.sigma_rhat, opt.lambda1, a.dr.data());
      break;
  }
  backward_coeffs(P, B, a.dc.data(), a, G);
  out.total = out.position + opt.lambda1 * out.constraint + opt.lambda2 * out.velocity;
  return out;
}

template struct Activations<float>;
template struct Activations<double>;
template class Network<float>;
template class Network<double>;

}  // namespace gdpnet
