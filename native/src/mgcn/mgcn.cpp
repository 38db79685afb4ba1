#include "gdpnet/mgcn/mgcn.h"

#include "gdpnet/layers/activations.h"
#include "gdpnet/layers/linear.h"
#include "gdpnet/model/safetensors.h"
#include "gdpnet/optim/init.h"
#include "param_io.h"

#include <nlohmann/json.hpp>
#include <omp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <optional>
#include <random>
#include <set>

namespace gdpnet {

using layers::Activation;
using layers::ChebConvShape;
using nlohmann::json;

// ---------------------------------------------------------------- configuration

void MGCNConfig::validate() const {
  require(!orders.empty(), "MGCNConfig.orders: give at least one encoder column");
  for (int k : orders) require(k >= 1 && k <= 20, "MGCNConfig.orders: every K must be in [1, 20]");
  require(!filters.empty(), "MGCNConfig.filters: give at least one level");
  for (int f : filters) require(f >= 1 && f <= 1024, "MGCNConfig.filters: every filter count must be in [1, 1024]");
  require(latent >= 1 && latent <= 4096, "MGCNConfig.latent must be in [1, 4096]");
  require(decoder_order >= 1 && decoder_order <= 20, "MGCNConfig.decoder_order must be in [1, 20]");
}

std::string MGCNConfig::to_json() const {
  return json{{"orders", orders}, {"filters", filters}, {"latent", latent}, {"decoder_order", decoder_order},
              {"softmax_fusion", softmax_fusion}, {"tanh_latent", tanh_latent}}.dump();
}

MGCNConfig MGCNConfig::from_json(const std::string& text, const std::string& what) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw FormatError(what + ": not valid JSON (" + e.what() + ")");
  }
  if (!j.is_object()) throw FormatError(what + ": expected a JSON object");
  static const std::set<std::string> known{"orders", "filters", "latent", "decoder_order", "softmax_fusion",
                                           "tanh_latent"};
  for (auto it = j.begin(); it != j.end(); ++it)
    if (!known.count(it.key())) throw FormatError(what + ": unknown field '" + it.key() + "'");
  MGCNConfig c;
  // An integer that fits in int, or nullopt (a larger one would wrap into a valid size).
  auto as_int = [](const json& e) -> std::optional<int> {
    if (!e.is_number_integer()) return std::nullopt;
    if (e.is_number_unsigned())
      return e.get<uint64_t>() <= uint64_t(std::numeric_limits<int>::max()) ? std::optional<int>(int(e.get<uint64_t>()))
                                                                            : std::nullopt;
    const int64_t v = e.get<int64_t>();
    if (v < std::numeric_limits<int>::min() || v > std::numeric_limits<int>::max()) return std::nullopt;
    return int(v);
  };
  auto ints = [&](const char* key, std::vector<int>& out) {
    if (!j.contains(key)) return;
    const json& v = j[key];
    if (!v.is_array()) throw FormatError(what + ": field '" + key + "' must be a list of integers");
    out.clear();
    for (const json& e : v) {
      const std::optional<int> x = as_int(e);
      if (!x) throw FormatError(what + ": field '" + key + "' must be a list of integers in the int range");
      out.push_back(*x);
    }
  };
  auto integer = [&](const char* key, int& out) {
    if (!j.contains(key)) return;
    const std::optional<int> x = as_int(j[key]);
    if (!x) throw FormatError(what + ": field '" + key + "' must be an integer in the int range");
    out = *x;
  };
  ints("orders", c.orders);
  ints("filters", c.filters);
  integer("latent", c.latent);
  integer("decoder_order", c.decoder_order);
  for (auto [key, out] : {std::pair<const char*, bool*>{"softmax_fusion", &c.softmax_fusion},
                           std::pair<const char*, bool*>{"tanh_latent", &c.tanh_latent}}) {
    if (!j.contains(key)) continue;
    if (!j[key].is_boolean()) throw FormatError(what + ": field '" + key + "' must be a boolean");
    *out = j[key].get<bool>();
  }
  try {
    c.validate();
  } catch (const InvalidArgument& e) {
    throw FormatError(what + ": " + e.what());
  }
  return c;
}

void MGCNTrainOptions::validate() const {
  require(epochs >= 0, "MGCN train: epochs must be >= 0");
  require(batch >= 1, "MGCN train: batch must be >= 1");
  require(std::isfinite(learning_rate) && learning_rate > 0, "MGCN train: learning_rate must be > 0");
  require(std::isfinite(lr_decay) && lr_decay > 0 && lr_decay <= 1, "MGCN train: lr_decay must be in (0, 1]");
  require(beta1 >= 0 && beta1 < 1 && beta2 >= 0 && beta2 < 1 && adam_eps > 0, "MGCN train: bad Adam settings");
  require(max_frames >= 0, "MGCN train: max_frames must be >= 0 (0: every frame)");
  require(threads >= 0, "MGCN train: threads must be >= 0");
  require(progress_every >= 1, "MGCN train: progress_every must be >= 1");
}

void FrameSource::displacement(int64_t i, int64_t n3, float* out) const {
  const float* v = data + i * n3;
  if (!templates) {
    std::copy(v, v + n3, out);
    return;
  }
  const float* t = templates + int64_t(template_index ? template_index[i] : 0) * n3;
  for (int64_t k = 0; k < n3; ++k) out[k] = v[k] - t[k];
}

void FrameSource::validate(int64_t vertices) const {
  require(frames >= 0, "frames: the frame count must be >= 0");
  require(frames == 0 || data, "frames: no data");
  if (!templates) {
    require(!template_index, "template_index given without templates");
    return;
  }
  require(num_templates >= 1, "templates: give at least one template");
  require(template_index || num_templates == 1, "template_index is needed with more than one template");
  if (template_index)
    for (int64_t i = 0; i < frames; ++i)
      require(template_index[i] >= 0 && template_index[i] < num_templates,
              "template_index[" + std::to_string(i) + "] = " + std::to_string(template_index[i]) +
                  " is outside [0, " + std::to_string(num_templates) + ")");
  for (int64_t k = 0; k < int64_t(num_templates) * vertices * 3; ++k)
    require(std::isfinite(templates[k]), "templates contain a non-finite value");
}

// ---------------------------------------------------------------- layout

int MGCNLayout::add(const std::string& name, std::vector<int64_t> shape) {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  info_.push_back(ParamInfo{name, std::move(shape), total_, n});
  total_ += (n + 15) / 16 * 16;
  return int(info_.size()) - 1;
}

MGCNLayout::MGCNLayout(const MGCNConfig& c, const std::vector<int>& sizes) {
  const int L = int(c.filters.size());
  require(int(sizes.size()) >= L + 1, "MGCN: the hierarchy has " + std::to_string(sizes.size()) +
                                          " levels, the config's " + std::to_string(L) + " filters need " +
                                          std::to_string(L + 1));
  for (int l = 0; l < L; ++l) enc_in.push_back(l == 0 ? 3 : c.filters[size_t(l) - 1]);
  dec_in.assign(size_t(L), 0);
  dec_out.assign(size_t(L), 0);
  for (int l = L - 1; l >= 0; --l) {
    dec_in[size_t(l)] = l == L - 1 ? c.filters[size_t(L) - 1] : dec_out[size_t(l) + 1];
    dec_out[size_t(l)] = l == 0 ? 3 : c.filters[size_t(l) - 1];
  }
  flat = sizes[size_t(L)] * c.filters[size_t(L) - 1];
  for (size_t col = 0; col < c.orders.size(); ++col) {
    enc_w.emplace_back();
    enc_b.emplace_back();
    for (int l = 0; l < L; ++l) {
      const std::string p = "enc" + std::to_string(col) + ".conv" + std::to_string(l);
      enc_w.back().push_back(add(p + ".weight", {int64_t(c.orders[col]) * enc_in[size_t(l)], c.filters[size_t(l)]}));
      enc_b.back().push_back(add(p + ".bias", {c.filters[size_t(l)]}));
    }
  }
  fusion = add("fusion.alpha", {int64_t(c.orders.size())});
  enc_fc_w = add("enc.fc.weight", {c.latent, flat});
  enc_fc_b = add("enc.fc.bias", {c.latent});
  dec_fc_w = add("dec.fc.weight", {flat, c.latent});
  dec_fc_b = add("dec.fc.bias", {flat});
  dec_w.assign(size_t(L), -1);
  dec_b.assign(size_t(L), -1);
  for (int l = L - 1; l >= 0; --l) {
    const std::string p = "dec.conv" + std::to_string(l);
    dec_w[size_t(l)] = add(p + ".weight", {int64_t(c.decoder_order) * dec_in[size_t(l)], dec_out[size_t(l)]});
    dec_b[size_t(l)] = add(p + ".bias", {dec_out[size_t(l)]});
  }
}

// ---------------------------------------------------------------- network

template <typename T>
void frames_to_vertex_major(int batch, int n, int c, const T* in, T* out) {
  for (int b = 0; b < batch; ++b)
    for (int v = 0; v < n; ++v)
      for (int k = 0; k < c; ++k) out[(int64_t(v) * batch + b) * c + k] = in[(int64_t(b) * n + v) * c + k];
}

template <typename T>
void vertex_major_to_frames(int batch, int n, int c, const T* in, T* out) {
  for (int v = 0; v < n; ++v)
    for (int b = 0; b < batch; ++b)
      for (int k = 0; k < c; ++k) out[(int64_t(b) * n + v) * c + k] = in[(int64_t(v) * batch + b) * c + k];
}

template <typename T>
MGCNNet<T>::MGCNNet(const MGCNConfig& config, const mesh::MeshHierarchy& h) : cfg_(config) {
  cfg_.validate();
  const int L = int(cfg_.filters.size());
  layout_ = std::make_shared<const MGCNLayout>(cfg_, h.sizes());
  for (int l = 0; l <= L; ++l) sizes_.push_back(h.size(l));
  for (int l = 0; l < L; ++l) {
    lap_.emplace_back(h.levels[size_t(l)].laplacian);
    down_.emplace_back(h.down[size_t(l)]);
    down_t_.push_back(down_.back().transpose());
    up_.emplace_back(h.up[size_t(l)]);
    up_t_.push_back(up_.back().transpose());
  }
}

template <typename T>
void MGCNNet<T>::init_params(uint64_t seed, T* params) const {
  optim::UniformSource uniform(seed);
  const MGCNLayout& lay = *layout_;
  std::fill(params, params + lay.total(), T(0));
  auto glorot = [&](int w, int64_t fan_in, int64_t fan_out) {
    const ParamInfo& p = lay.tensors()[size_t(w)];
    optim::glorot_uniform(uniform, double(fan_in), double(fan_out), p.size, params + p.offset);
  };
  for (const auto& col : lay.enc_w)
    for (int w : col) glorot(w, lay.tensors()[size_t(w)].shape[0], lay.tensors()[size_t(w)].shape[1]);
  glorot(lay.enc_fc_w, lay.flat, cfg_.latent);
  glorot(lay.dec_fc_w, cfg_.latent, lay.flat);
  for (int w : lay.dec_w) glorot(w, lay.tensors()[size_t(w)].shape[0], lay.tensors()[size_t(w)].shape[1]);
  const ParamInfo& f = lay.tensors()[size_t(lay.fusion)];
  for (int64_t i = 0; i < f.size; ++i) params[f.offset + i] = cfg_.softmax_fusion ? T(0) : T(1) / T(f.size);
}

template <typename T>
void MGCNNet<T>::resize(MGCNActs<T>& a, int B, Use use) const {
  if (a.capacity >= B && a.use == int(use)) return;
  const MGCNLayout& lay = *layout_;
  const int L = int(cfg_.filters.size()), C = int(cfg_.orders.size());
  const int F = cfg_.filters.back();
  const bool enc = use != Use::Decode, dec = use != Use::Encode, train = use == Use::Train;
  auto sized = [](AVec<T>& v, int64_t n, bool need) { v.assign(need ? size_t(n) : 0, T(0)); };
  a = MGCNActs<T>{};
  a.capacity = B;
  a.use = int(use);
  sized(a.x, int64_t(sizes_[0]) * B * 3, enc);
  a.col.assign(size_t(C), {});
  a.a.assign(size_t(C), {});
  a.h.assign(size_t(C), {});
  int64_t max_col = 0, max_feat = int64_t(sizes_[0]) * B * 3;
  for (int c = 0; c < C && enc; ++c)
    for (int l = 0; l < L; ++l) {
      const int64_t n = int64_t(sizes_[size_t(l)]) * B, f = cfg_.filters[size_t(l)];
      a.col[size_t(c)].emplace_back(l == 0 ? 0 : size_t(n * cfg_.orders[size_t(c)] * lay.enc_in[size_t(l)]));
      a.a[size_t(c)].emplace_back(size_t(n * f));
      a.h[size_t(c)].emplace_back(size_t(int64_t(sizes_[size_t(l) + 1]) * B * f));
      max_col = std::max<int64_t>(max_col, int64_t(a.col[size_t(c)].back().size()));
      max_feat = std::max({max_feat, n * f, n * lay.enc_in[size_t(l)]});
    }
  const int64_t kmax = *std::max_element(cfg_.orders.begin(), cfg_.orders.end());
  sized(a.col0, int64_t(sizes_[0]) * B * kmax * 3, enc);
  sized(a.tmp0, int64_t(sizes_[0]) * B * kmax * 3, enc);
  const int64_t nl = int64_t(sizes_[size_t(L)]) * B;
  sized(a.z, nl * F, enc);
  sized(a.zf, int64_t(B) * lay.flat, enc);
  sized(a.r, int64_t(B) * cfg_.latent, true);
  sized(a.g, nl * F, dec);
  sized(a.gf, int64_t(B) * lay.flat, dec);
  for (int l = 0; l < L && dec; ++l) {
    const int64_t n = int64_t(sizes_[size_t(l)]) * B;
    a.u.emplace_back(size_t(n * lay.dec_in[size_t(l)]));
    a.col_dec.emplace_back(size_t(n * cfg_.decoder_order * lay.dec_in[size_t(l)]));
    a.out.emplace_back(size_t(n * lay.dec_out[size_t(l)]));
    max_col = std::max<int64_t>(max_col, int64_t(a.col_dec.back().size()));
    max_feat = std::max({max_feat, n * lay.dec_in[size_t(l)], n * lay.dec_out[size_t(l)],
                         int64_t(sizes_[size_t(l) + 1]) * B * lay.dec_in[size_t(l)]});
  }
  sized(a.dA, max_feat, train);
  sized(a.dB, max_feat, train);
  sized(a.dcol, max_col, train);
  sized(a.dz, nl * F, train);
  sized(a.dzf, int64_t(B) * lay.flat, train);
  sized(a.dgf, int64_t(B) * lay.flat, train);
  sized(a.dr, int64_t(B) * cfg_.latent, train);
}

namespace {
template <typename T>
std::vector<T> fusion_w(const MGCNConfig& c, const T* alpha) {
  const size_t C = c.orders.size();
  std::vector<T> w(alpha, alpha + C);
  if (!c.softmax_fusion) return w;
  const T m = *std::max_element(w.begin(), w.end());
  T s = 0;
  for (auto& v : w) s += (v = std::exp(v - m));
  for (auto& v : w) v /= s;
  return w;
}
}  // namespace

template <typename T>
void MGCNNet<T>::encode(const T* P, int B, const T* x, MGCNActs<T>& a) const {
  const MGCNLayout& lay = *layout_;
  const int L = int(cfg_.filters.size()), C = int(cfg_.orders.size()), F = cfg_.filters.back();
  const auto& t = lay.tensors();
  std::copy(x, x + int64_t(sizes_[0]) * B * 3, a.x.begin());
  // Level 0: every column's input is x, so the Chebyshev basis T_0..T_{K_max-1} is shared.
  const int kmax = *std::max_element(cfg_.orders.begin(), cfg_.orders.end());
  layers::cheb_basis(ChebConvShape{sizes_[0], B, 3, cfg_.filters[0], kmax}, lap_[0], a.x.data(), a.col0.data(),
                     a.tmp0.data());
  for (int c = 0; c < C; ++c) {
    const T* in = a.x.data();
    for (int l = 0; l < L; ++l) {
      const ChebConvShape s{sizes_[size_t(l)], B, lay.enc_in[size_t(l)], cfg_.filters[size_t(l)], cfg_.orders[size_t(c)]};
      T* act = a.a[size_t(c)][size_t(l)].data();
      const T* w = P + t[size_t(lay.enc_w[size_t(c)][size_t(l)])].offset;
      const T* b = P + t[size_t(lay.enc_b[size_t(c)][size_t(l)])].offset;
      if (l == 0)
        layers::cheb_filter(s, a.col0.data(), kmax, w, b, act);
      else
        layers::cheb_conv_forward(s, lap_[size_t(l)], in, w, b, a.col[size_t(c)][size_t(l)].data(), act);
      layers::activation_forward(Activation::ReLU, s.out_size(), act);
      layers::graph_pool_forward(down_[size_t(l)], B, s.c_out, act, a.h[size_t(c)][size_t(l)].data());
      in = a.h[size_t(c)][size_t(l)].data();
    }
  }
  const std::vector<T> w = fusion_w(cfg_, P + t[size_t(lay.fusion)].offset);
  const int64_t nz = int64_t(sizes_[size_t(L)]) * B * F;
  for (int64_t i = 0; i < nz; ++i) {
    T s = 0;
    for (int c = 0; c < C; ++c) s += w[size_t(c)] * a.h[size_t(c)][size_t(L) - 1][size_t(i)];
    a.z[size_t(i)] = s;
  }
  vertex_major_to_frames(B, sizes_[size_t(L)], F, a.z.data(), a.zf.data());
  layers::linear_forward(B, lay.flat, cfg_.latent, a.zf.data(), P + t[size_t(lay.enc_fc_w)].offset,
                         P + t[size_t(lay.enc_fc_b)].offset, a.r.data());
  if (cfg_.tanh_latent) layers::activation_forward(Activation::Tanh, int64_t(B) * cfg_.latent, a.r.data());
}

template <typename T>
void MGCNNet<T>::decode(const T* P, int B, const T* r, MGCNActs<T>& a) const {
  const MGCNLayout& lay = *layout_;
  const int L = int(cfg_.filters.size()), F = cfg_.filters.back();
  const auto& t = lay.tensors();
  if (r != a.r.data()) std::copy(r, r + int64_t(B) * cfg_.latent, a.r.begin());
  layers::linear_forward(B, cfg_.latent, lay.flat, a.r.data(), P + t[size_t(lay.dec_fc_w)].offset,
                         P + t[size_t(lay.dec_fc_b)].offset, a.gf.data());
  frames_to_vertex_major(B, sizes_[size_t(L)], F, a.gf.data(), a.g.data());
  const T* in = a.g.data();
  for (int l = L - 1; l >= 0; --l) {
    const ChebConvShape s{sizes_[size_t(l)], B, lay.dec_in[size_t(l)], lay.dec_out[size_t(l)], cfg_.decoder_order};
    layers::graph_pool_forward(up_[size_t(l)], B, s.c_in, in, a.u[size_t(l)].data());
    T* out = a.out[size_t(l)].data();
    layers::cheb_conv_forward(s, lap_[size_t(l)], a.u[size_t(l)].data(), P + t[size_t(lay.dec_w[size_t(l)])].offset,
                              P + t[size_t(lay.dec_b[size_t(l)])].offset, a.col_dec[size_t(l)].data(), out);
    if (l > 0) layers::activation_forward(Activation::ReLU, s.out_size(), out);
    in = out;
  }
}

template <typename T>
double MGCNNet<T>::loss_and_grad(const T* P, int B, const T* x, T loss_scale, MGCNActs<T>& a, T* G) const {
  const MGCNLayout& lay = *layout_;
  const int L = int(cfg_.filters.size()), C = int(cfg_.orders.size()), F = cfg_.filters.back();
  const auto& t = lay.tensors();
  encode(P, B, x, a);
  decode(P, B, a.r.data(), a);
  // d loss / d y into dA (N_0, B, 3)
  const int64_t n0 = int64_t(sizes_[0]) * B * 3;
  double sum = 0;
  for (int64_t i = 0; i < n0; ++i) {
    const T d = a.out[0][size_t(i)] - a.x[size_t(i)];
    sum += double(d) * double(d);
    a.dA[size_t(i)] = T(2) * loss_scale * d;
  }
  // Decoder, level 0 up to L-1: cur = dL/d(out[l]) in dA.
  for (int l = 0; l < L; ++l) {
    const ChebConvShape s{sizes_[size_t(l)], B, lay.dec_in[size_t(l)], lay.dec_out[size_t(l)], cfg_.decoder_order};
    if (l > 0) layers::activation_backward(Activation::ReLU, s.out_size(), a.out[size_t(l)].data(), a.dA.data());
    std::fill_n(a.dB.begin(), s.in_size(), T(0));
    layers::cheb_conv_backward(s, lap_[size_t(l)], a.dA.data(), a.col_dec[size_t(l)].data(),
                               P + t[size_t(lay.dec_w[size_t(l)])].offset, a.dcol.data(), a.dB.data(),
                               G + t[size_t(lay.dec_w[size_t(l)])].offset, G + t[size_t(lay.dec_b[size_t(l)])].offset);
    std::fill_n(a.dA.begin(), int64_t(sizes_[size_t(l) + 1]) * B * s.c_in, T(0));
    layers::graph_pool_backward(up_t_[size_t(l)], B, s.c_in, a.dB.data(), a.dA.data());
  }
  vertex_major_to_frames(B, sizes_[size_t(L)], F, a.dA.data(), a.dgf.data());
  std::fill(a.dr.begin(), a.dr.begin() + int64_t(B) * cfg_.latent, T(0));
  layers::linear_backward(B, cfg_.latent, lay.flat, a.dgf.data(), a.r.data(), P + t[size_t(lay.dec_fc_w)].offset,
                          a.dr.data(), G + t[size_t(lay.dec_fc_w)].offset, G + t[size_t(lay.dec_fc_b)].offset);
  if (cfg_.tanh_latent) layers::activation_backward(Activation::Tanh, int64_t(B) * cfg_.latent, a.r.data(), a.dr.data());
  std::fill(a.dzf.begin(), a.dzf.begin() + int64_t(B) * lay.flat, T(0));
  layers::linear_backward(B, lay.flat, cfg_.latent, a.dr.data(), a.zf.data(), P + t[size_t(lay.enc_fc_w)].offset,
                          a.dzf.data(), G + t[size_t(lay.enc_fc_w)].offset, G + t[size_t(lay.enc_fc_b)].offset);
  frames_to_vertex_major(B, sizes_[size_t(L)], F, a.dzf.data(), a.dz.data());
  // Fusion: z = sum_c w_c h_c.
  const int64_t nz = int64_t(sizes_[size_t(L)]) * B * F;
  const T* alpha = P + t[size_t(lay.fusion)].offset;
  T* dalpha = G + t[size_t(lay.fusion)].offset;
  const std::vector<T> w = fusion_w(cfg_, alpha);
  std::vector<T> dw(size_t(C), T(0));
  for (int c = 0; c < C; ++c) {
    const T* h = a.h[size_t(c)][size_t(L) - 1].data();
    T s = 0;
    for (int64_t i = 0; i < nz; ++i) s += h[i] * a.dz[size_t(i)];
    dw[size_t(c)] = s;
  }
  T mean = 0;
  for (int c = 0; c < C; ++c) mean += w[size_t(c)] * dw[size_t(c)];
  for (int c = 0; c < C; ++c) dalpha[c] += cfg_.softmax_fusion ? w[size_t(c)] * (dw[size_t(c)] - mean) : dw[size_t(c)];
  // Encoder columns, level L-1 down to 0: cur = dL/d(h_{l+1}) in dA.
  const int kmax = *std::max_element(cfg_.orders.begin(), cfg_.orders.end());
  for (int c = 0; c < C; ++c) {
    for (int64_t i = 0; i < nz; ++i) a.dA[size_t(i)] = w[size_t(c)] * a.dz[size_t(i)];
    for (int l = L - 1; l >= 0; --l) {
      const ChebConvShape s{sizes_[size_t(l)], B, lay.enc_in[size_t(l)], cfg_.filters[size_t(l)], cfg_.orders[size_t(c)]};
      std::fill_n(a.dB.begin(), s.out_size(), T(0));
      layers::graph_pool_backward(down_t_[size_t(l)], B, s.c_out, a.dA.data(), a.dB.data());
      layers::activation_backward(Activation::ReLU, s.out_size(), a.a[size_t(c)][size_t(l)].data(), a.dB.data());
      T* dw = G + t[size_t(lay.enc_w[size_t(c)][size_t(l)])].offset;
      T* db = G + t[size_t(lay.enc_b[size_t(c)][size_t(l)])].offset;
      if (l == 0) {  // the input needs no gradient
        layers::cheb_filter_backward(s, a.dB.data(), a.col0.data(), kmax, dw, db);
        continue;
      }
      std::fill_n(a.dA.begin(), s.in_size(), T(0));
      layers::cheb_conv_backward(s, lap_[size_t(l)], a.dB.data(), a.col[size_t(c)][size_t(l)].data(),
                                 P + t[size_t(lay.enc_w[size_t(c)][size_t(l)])].offset, a.dcol.data(), a.dA.data(),
                                 dw, db);
    }
  }
  return sum;
}

template class MGCNNet<float>;
template class MGCNNet<double>;
template void frames_to_vertex_major<float>(int, int, int, const float*, float*);
template void frames_to_vertex_major<double>(int, int, int, const double*, double*);
template void vertex_major_to_frames<float>(int, int, int, const float*, float*);
template void vertex_major_to_frames<double>(int, int, int, const double*, double*);

}  // namespace gdpnet

// ---------------------------------------------------------------- model

namespace gdpnet {

namespace {
constexpr const char* kMgcnFormat = "gdpnet-mgcn";
constexpr const char* kMgcnFormatVersion = "1";

constexpr int kMicroBatch = 8;

int thread_count(int requested) { return std::max(1, requested > 0 ? requested : omp_get_max_threads()); }

/// Frames [begin, begin + n) of `order` (or of the identity when order is null) as
/// normalised, vertex-major (N, n, 3) rows; `tmp` is (n, N, 3) scratch.
void gather_normalised(const FrameSource& src, const int64_t* order, int64_t begin, int n, int64_t n3,
                       const AVec<float>& mean, float scale, AVec<float>& tmp, float* out) {
  const float inv = 1.f / scale;
  for (int b = 0; b < n; ++b) {
    const int64_t f = order ? order[begin + b] : begin + b;
    float* row = tmp.data() + int64_t(b) * n3;
    src.displacement(f, n3, row);
    for (int64_t k = 0; k < n3; ++k) {
      if (!std::isfinite(row[k]))
        throw InvalidArgument("frames contain a non-finite value (NaN or Inf) at frame " + std::to_string(f));
      row[k] = (row[k] - mean[size_t(k)]) * inv;
    }
  }
  frames_to_vertex_major(n, int(n3 / 3), 3, tmp.data(), out);
}

/// Runs body(chunk_begin, chunk_size, thread_state) over [0, total) in chunks, in
/// parallel, with progress/cancel on the calling thread and exceptions rethrown.
template <typename State, typename Init, typename Body>
void for_chunks(int64_t total, int chunk, int threads, const ProgressFn& progress, const CancelFn& cancel,
                const char* what, Init&& init, Body&& body) {
  const int64_t nchunks = (total + chunk - 1) / chunk;
  std::atomic<int64_t> done{0};
  std::atomic<bool> stop{false};
  std::exception_ptr error;
#pragma omp parallel num_threads(int(std::max<int64_t>(1, std::min<int64_t>(threads, nchunks))))
  {
    State st;
    bool ready = false;
#pragma omp for schedule(dynamic, 1)
    for (int64_t ci = 0; ci < nchunks; ++ci) {
      if (stop.load()) continue;
      try {
        if (!ready) {
          init(st);
          ready = true;
        }
        const int64_t begin = ci * chunk;
        body(begin, int(std::min<int64_t>(chunk, total - begin)), st);
        done += std::min<int64_t>(chunk, total - begin);
        if (omp_get_thread_num() == 0) {
          if (progress) progress(done.load(), total);
          if (cancel && cancel()) stop = true;
        }
      } catch (...) {
#pragma omp critical(gdpnet_mgcn_error)
        if (!error) error = std::current_exception();
        stop = true;
      }
    }
  }
  if (error) std::rethrow_exception(error);
  if (stop) throw Cancelled(std::string(what) + " cancelled");
  if (progress) progress(total, total);
}
}  // namespace

MGCN::MGCN(MGCNConfig config, mesh::MeshHierarchy hierarchy, uint64_t seed) : hier_(std::move(hierarchy)) {
  net_ = std::make_shared<MGCNNet<float>>(config, hier_);
  params_.assign(size_t(net_->layout().total()), 0.f);
  net_->init_params(seed, params_.data());
  adam_ = optim::Adam(params_.size());
  mean_.assign(size_t(net_->vertices()) * 3, 0.f);
}

std::vector<float> MGCN::fusion_weights() const {
  const ParamInfo& p = net_->layout().tensors()[size_t(net_->layout().fusion)];
  return fusion_w(config(), params_.data() + p.offset);
}

void MGCN::compute_normalisation(const FrameSource& src, const std::vector<int64_t>& frames) {
  const int64_t n3 = int64_t(net_->vertices()) * 3;
  std::vector<double> sum(size_t(n3), 0.0);
  std::vector<float> row(static_cast<size_t>(n3));
  for (int64_t f : frames) {
    src.displacement(f, n3, row.data());
    for (int64_t k = 0; k < n3; ++k) {
      require(std::isfinite(row[size_t(k)]), "frames contain a non-finite value (NaN or Inf) at frame " + std::to_string(f));
      sum[size_t(k)] += row[size_t(k)];
    }
  }
  for (int64_t k = 0; k < n3; ++k) mean_[size_t(k)] = float(sum[size_t(k)] / double(frames.size()));
  double ss = 0;
  for (int64_t f : frames) {
    src.displacement(f, n3, row.data());
    for (int64_t k = 0; k < n3; ++k) {
      const double d = double(row[size_t(k)]) - mean_[size_t(k)];
      ss += d * d;
    }
  }
  const double rms = std::sqrt(ss / (double(frames.size()) * double(n3)));
  scale_ = rms > 1e-12 ? float(rms) : 1.f;
  normalised_ = true;
}

std::vector<double> MGCN::train(const FrameSource& src, const MGCNTrainOptions& opt, const MGCNProgressFn& progress,
                                const CancelFn& cancel) {
  opt.validate();
  const int64_t N = net_->vertices(), n3 = N * 3;
  src.validate(N);
  require(src.frames >= 1, "MGCN train: no frames");
  std::vector<int64_t> frames;
  const int64_t n = opt.max_frames > 0 ? std::min(opt.max_frames, src.frames) : src.frames;
  for (int64_t j = 0; j < n; ++j) frames.push_back(j * src.frames / n);  // evenly spaced subsample
  if (!normalised_) compute_normalisation(src, frames);

  const int T = std::min(thread_count(opt.threads), opt.batch);
  // Each thread runs its share of the batch in micro-batches of at most kMicroBatch
  // frames: the level-0 buffers then stay in cache (measured: 1.5x faster than 16).
  const int per_thread = std::min((opt.batch + T - 1) / T, kMicroBatch);
  struct Worker {
    MGCNActs<float> act;
    AVec<float> grads, tmp, x;
    double sum = 0;
  };
  std::vector<Worker> workers(static_cast<size_t>(T));
  for (auto& w : workers) {
    net_->resize(w.act, per_thread);
    w.grads.assign(params_.size(), 0.f);
    w.tmp.assign(size_t(per_thread * n3), 0.f);
    w.x.assign(size_t(per_thread * n3), 0.f);
  }
  AVec<float> grads(params_.size());
  const int64_t steps = (n + opt.batch - 1) / opt.batch;
  const auto t0 = std::chrono::steady_clock::now();
  auto seconds = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  std::vector<double> history;
  std::vector<int64_t> order(frames);
  optim::AdamConfig adam;
  adam.beta1 = float(opt.beta1);
  adam.beta2 = float(opt.beta2);
  adam.eps = float(opt.adam_eps);  // the frames are normalised to unit RMS: an absolute eps
  for (int epoch = 0; epoch < opt.epochs; ++epoch) {
    std::mt19937_64 rng(opt.seed * 1000003ull + uint64_t(epoch));
    order = frames;
    for (int64_t i = n - 1; i > 0; --i) std::swap(order[size_t(i)], order[size_t(rng() % uint64_t(i + 1))]);
    adam.learning_rate = float(opt.learning_rate * std::pow(opt.lr_decay, epoch));
    double epoch_sum = 0;
    int64_t epoch_count = 0;
    for (int64_t s = 0; s < steps; ++s) {
      const int64_t begin = s * opt.batch;
      const int B = int(std::min<int64_t>(opt.batch, n - begin));
      const float scale = 1.f / float(double(B) * double(n3));
      std::exception_ptr error;
#pragma omp parallel num_threads(T)
      {
        Worker& w = workers[size_t(omp_get_thread_num())];
        const int t = omp_get_thread_num(), lo = B * t / T, hi = B * (t + 1) / T;
        std::fill(w.grads.begin(), w.grads.end(), 0.f);
        w.sum = 0;
        if (hi > lo) {
          try {
            for (int mb = lo; mb < hi; mb += kMicroBatch) {
              const int nb = std::min(kMicroBatch, hi - mb);
              gather_normalised(src, order.data(), begin + mb, nb, n3, mean_, scale_, w.tmp, w.x.data());
              w.sum += net_->loss_and_grad(params_.data(), nb, w.x.data(), scale, w.act, w.grads.data());
            }
          } catch (...) {
#pragma omp critical(gdpnet_mgcn_error)
            if (!error) error = std::current_exception();
          }
        }
#pragma omp barrier
#pragma omp for schedule(static)
        for (int64_t i = 0; i < int64_t(grads.size()); ++i) {
          float g = 0;
          for (int k = 0; k < T; ++k) g += workers[size_t(k)].grads[size_t(i)];  // fixed order
          grads[size_t(i)] = g;
        }
      }
      if (error) std::rethrow_exception(error);
      ++steps_;
      adam_.update(adam, steps_, params_.data(), grads.data(), thread_count(opt.threads));
      for (const auto& w : workers) epoch_sum += w.sum;
      epoch_count += int64_t(B) * n3;
      const bool end = s + 1 == steps;
      if (progress && (end || (s + 1) % opt.progress_every == 0))
        progress(MGCNProgress{epoch, opt.epochs, s + 1, steps, epoch_sum / double(epoch_count), end, seconds()});
      if (cancel && cancel()) throw Cancelled("MGCN training cancelled");
    }
    history.push_back(epoch_sum / double(std::max<int64_t>(1, epoch_count)));
  }
  return history;
}

void MGCN::encode(const FrameSource& src, float* out, int threads, int chunk, const ProgressFn& progress,
                  const CancelFn& cancel) const {
  const int64_t N = net_->vertices(), n3 = N * 3;
  src.validate(N);
  require(chunk >= 1, "MGCN encode: chunk must be >= 1");
  if (src.frames == 0) return;
  const int latent = config().latent;
  struct State {
    MGCNActs<float> act;
    AVec<float> tmp, x;
  };
  for_chunks<State>(
      src.frames, chunk, thread_count(threads), progress, cancel, "MGCN encoding",
      [&](State& st) {
        net_->resize(st.act, chunk, MGCNNet<float>::Use::Encode);
        st.tmp.assign(size_t(chunk * n3), 0.f);
        st.x.assign(size_t(chunk * n3), 0.f);
      },
      [&](int64_t begin, int b, State& st) {
        gather_normalised(src, nullptr, begin, b, n3, mean_, scale_, st.tmp, st.x.data());
        net_->encode(params_.data(), b, st.x.data(), st.act);
        std::copy(st.act.r.begin(), st.act.r.begin() + int64_t(b) * latent, out + begin * latent);
      });
}

void MGCN::decode(int64_t frames, const float* latents, float* out, int threads) const {
  require(frames >= 0, "MGCN decode: the frame count must be >= 0");
  const int64_t N = net_->vertices(), n3 = N * 3;
  const int latent = config().latent, chunk = 8;
  for (int64_t i = 0; i < frames * latent; ++i)
    require(std::isfinite(latents[i]), "latents contain a non-finite value at frame " + std::to_string(i / latent));
  struct State {
    MGCNActs<float> act;
  };
  for_chunks<State>(
      frames, chunk, thread_count(threads), nullptr, nullptr, "MGCN decoding",
      [&](State& st) { net_->resize(st.act, chunk, MGCNNet<float>::Use::Decode); },
      [&](int64_t begin, int b, State& st) {
        net_->decode(params_.data(), b, latents + begin * latent, st.act);
        float* o = out + begin * n3;
        vertex_major_to_frames(b, int(N), 3, st.act.out[0].data(), o);
        for (int f = 0; f < b; ++f)
          for (int64_t k = 0; k < n3; ++k) o[f * n3 + k] = o[f * n3 + k] * scale_ + mean_[size_t(k)];
      });
}

// ---------------------------------------------------------------- files

void MGCN::save(const std::string& path) const {
  st::File f;
  const int levels = hier_.num_levels();
  f.metadata["format"] = kMgcnFormat;
  f.metadata["format_version"] = kMgcnFormatVersion;
  f.metadata["gdpnet_version"] = GDPNET_VERSION;
  f.metadata["config"] = config().to_json();
  f.metadata["levels"] = std::to_string(levels);
  f.metadata["normalised"] = normalised_ ? "1" : "0";
  f.metadata["steps"] = std::to_string(steps_);
  detail::put_params(f, net_->layout().tensors(), "param.", params_.data());
  const int64_t N = net_->vertices();
  f.tensors["norm.mean"] = st::Tensor{{N, 3}, std::vector<float>(mean_.begin(), mean_.end())};
  f.tensors["norm.scale"] = st::Tensor{{1}, {scale_}};
  auto as_float = [](const auto& m) {
    std::vector<float> v(size_t(m.size()));
    for (Eigen::Index i = 0; i < m.rows(); ++i)
      for (Eigen::Index j = 0; j < m.cols(); ++j) v[size_t(i * m.cols() + j)] = float(m(i, j));
    return v;
  };
  f.tensors["hier.vertices"] = st::Tensor{{N, 3}, as_float(hier_.levels[0].V)};
  for (int l = 0; l < levels; ++l) {
    const auto& F = hier_.levels[size_t(l)].F;
    f.tensors["hier.faces." + std::to_string(l)] = st::Tensor{{int64_t(F.rows()), 3}, as_float(F)};
  }
  for (int l = 0; l + 1 < levels; ++l) {
    const auto& k = hier_.kept[size_t(l)];
    f.tensors["hier.kept." + std::to_string(l)] = st::Tensor{{int64_t(k.size())}, std::vector<float>(k.begin(), k.end())};
    const auto& U = hier_.up[size_t(l)];
    const int64_t nf = U.rows();
    std::vector<float> idx(size_t(nf * 3), 0.f), w(size_t(nf * 3), 0.f);
    for (int64_t i = 0; i < nf; ++i) {
      int k = 0;
      for (mesh::SparseR::InnerIterator it(U, Eigen::Index(i)); it && k < 3; ++it, ++k) {
        idx[size_t(i * 3 + k)] = float(it.col());
        w[size_t(i * 3 + k)] = float(it.value());
      }
      for (; k < 3; ++k) idx[size_t(i * 3 + k)] = idx[size_t(i * 3)];  // weight 0
    }
    f.tensors["hier.up_index." + std::to_string(l)] = st::Tensor{{nf, 3}, idx};
    f.tensors["hier.up_weight." + std::to_string(l)] = st::Tensor{{nf, 3}, w};
  }
  st::write_file(path, f);
}

MGCN MGCN::load(const std::string& path) {
  const st::File f = st::read_file(path);
  const std::string what = path;
  const std::string& format = detail::meta_field(f, "format", what, "MGCN model");
  if (format != kMgcnFormat)
    throw FormatError(what + ": metadata 'format' is '" + format + "', expected '" + kMgcnFormat + "'");
  const std::string& version = detail::meta_field(f, "format_version", what, "MGCN model");
  if (version != kMgcnFormatVersion)
    throw FormatError(what + ": format_version is '" + version + "', this build reads " + kMgcnFormatVersion);
  const MGCNConfig cfg = MGCNConfig::from_json(detail::meta_field(f, "config", what, "MGCN model"), what + ": config");
  const std::string& lv = detail::meta_field(f, "levels", what, "MGCN model");
  int levels = 0;
  try {
    size_t used = 0;
    levels = std::stoi(lv, &used);
    if (used != lv.size()) levels = -1;
  } catch (const std::exception&) {
    levels = -1;
  }
  if (levels < int(cfg.filters.size()) + 1 || levels > 64)
    throw FormatError(what + ": metadata 'levels' is '" + lv + "', the config needs at least " +
                      std::to_string(cfg.filters.size() + 1));
  std::set<std::string> used;
  auto tensor = [&](const std::string& name, int64_t rows, int64_t cols) -> const st::Tensor& {
    auto it = f.tensors.find(name);
    if (it == f.tensors.end()) throw FormatError(what + ": tensor '" + name + "' is missing");
    const std::vector<int64_t>& s = it->second.shape;
    const bool ok = cols < 0 ? s.size() == 1 && (rows < 0 || s[0] == rows)
                             : s.size() == 2 && (rows < 0 || s[0] == rows) && s[1] == cols;
    if (!ok || (cols < 0 ? false : s[0] < 1))
      throw FormatError(what + ": tensor '" + name + "' has shape " + detail::shape_str(s) + ", expected " +
                        (rows < 0 ? std::string("*") : std::to_string(rows)) + (cols < 0 ? "" : " by " + std::to_string(cols)));
    used.insert(name);
    return it->second;
  };
  auto indices = [&](const st::Tensor& t, const std::string& name) {
    std::vector<int32_t> out;
    for (float v : t.data) {
      if (!(v >= 0) || v > 16777216.f || v != std::floor(v))
        throw FormatError(what + ": tensor '" + name + "' holds a value that is not a vertex index");
      out.push_back(int32_t(v));
    }
    return out;
  };
  const st::Tensor& v0 = tensor("hier.vertices", -1, 3);
  const int64_t N = v0.shape[0];
  MatR<double> V0 = CMapR<float>(v0.data.data(), N, 3).cast<double>();
  std::vector<MatR<int32_t>> faces;
  std::vector<std::vector<int32_t>> kept;
  std::vector<MatR<int32_t>> up_index;
  std::vector<MatR<double>> up_weight;
  int64_t n_prev = N;
  for (int l = 0; l < levels; ++l) {
    const std::string fn = "hier.faces." + std::to_string(l);
    const std::vector<int32_t> fi = indices(tensor(fn, -1, 3), fn);
    faces.push_back(Eigen::Map<const MatR<int32_t>>(fi.data(), Eigen::Index(fi.size() / 3), 3));
    if (l + 1 == levels) break;
    const std::string kn = "hier.kept." + std::to_string(l);
    kept.push_back(indices(tensor(kn, -1, -1), kn));
    const std::string in = "hier.up_index." + std::to_string(l), wn = "hier.up_weight." + std::to_string(l);
    const std::vector<int32_t> ui = indices(tensor(in, n_prev, 3), in);
    up_index.push_back(Eigen::Map<const MatR<int32_t>>(ui.data(), Eigen::Index(n_prev), 3));
    up_weight.push_back(CMapR<float>(tensor(wn, n_prev, 3).data.data(), n_prev, 3).cast<double>());
    n_prev = int64_t(kept.back().size());
  }
  mesh::MeshHierarchy h;
  try {
    h = mesh::assemble_hierarchy(V0, faces, kept, up_index, up_weight);
  } catch (const InvalidArgument& e) {
    throw FormatError(what + ": " + e.what());
  }
  MGCN m(cfg, std::move(h), 0);
  for (const ParamInfo& p : m.net_->layout().tensors()) used.insert("param." + p.name);
  detail::take_params(f, m.net_->layout().tensors(), "param.", m.params_.data(), what);
  const st::Tensor& mean = tensor("norm.mean", N, 3);
  m.mean_.assign(mean.data.begin(), mean.data.end());
  const st::Tensor& scale = tensor("norm.scale", 1, -1);
  if (!(scale.data[0] > 0)) throw FormatError(what + ": norm.scale must be positive");
  m.scale_ = scale.data[0];
  m.normalised_ = detail::meta_field(f, "normalised", what, "MGCN model") == "1";
  for (const auto& kv : f.tensors)
    if (!used.count(kv.first)) throw FormatError(what + ": unexpected tensor '" + kv.first + "'");
  return m;
}

}  // namespace gdpnet
