// MGCN geometry autoencoder (docs/spec.md §3): the mesh encoder whose latent r_hat(y)
// GDPnet's latent is constrained towards. Multi-column Chebyshev graph convolutions
// (Li et al. 2019) on the COMA recipe (Ranjan et al. 2018), see docs/mgcn.md.
//
// Per frame, with levels l = 0..L-1 of a mesh hierarchy (N_0 > N_1 > ... > N_L):
//   x   (N_0, 3)    = (displacement - mean) / scale           normalised input
//   encoder column c (order K_c), shared hierarchy:
//     h_0 = x;  a_l = relu(cheb_{K_c}(h_l) at level l) (N_l, f_l);  h_{l+1} = D_l a_l
//   z   (N_L, f_{L-1}) = sum_c w_c h_L^c,  w = softmax(alpha) (or w = alpha, plain)
//   r   (latent)       = tanh(W_e flatten(z) + b_e)            r_hat (tanh_latent; else linear)
//   g   (N_L, f_{L-1}) = reshape(W_d r + b_d)
//   decoder l = L-1..0: g = cheb_{K_dec}(U_l g) at level l, relu except at l = 0,
//     channels f_{L-1} -> f_{L-2} -> ... -> f_0 -> 3
//   y   (N_0, 3)       = g,  reconstruction of x;  displacement = y * scale + mean
// Loss: mean over frames, vertices and xyz of (y - x)^2.
//
// Internally activations are vertex-major (N, B, C) (layers/graph_pool.h); frames
// cross the API as (F, N, 3) row-major.
#pragma once

#include "gdpnet/common.h"
#include "gdpnet/layers/cheb_conv.h"
#include "gdpnet/mgcn/mesh_hierarchy.h"
#include "gdpnet/model/model.h"  // ParamInfo
#include "gdpnet/optim/adam.h"

#include <memory>
#include <string>
#include <vector>

namespace gdpnet {

/// Architecture of the MGCN (defaults: the documented model, docs/mgcn.md).
struct MGCNConfig {
  std::vector<int> orders{2, 4, 6};          ///< Chebyshev order K of every encoder column
  std::vector<int> filters{16, 16, 16, 32};  ///< encoder filters per level (L = size, needs L+1 levels)
  int latent = 64;                           ///< size of r_hat
  /// K of the decoder's convolutions (one column). 3, not COMA's 6: the training step
  /// is about 30% faster for 5% more reconstruction error (docs/mgcn.md).
  int decoder_order = 3;
  bool softmax_fusion = true;                ///< w = softmax(alpha) (alpha = 0: equal); false: w = alpha (1/C)
  /// r_hat = tanh(W_e z + b_e), in (-1, 1) like GDPnet's latent r (which is tanh-bounded),
  /// so that the Huber constraint can be met; false: linear latent as in COMA (its values
  /// then reach ~100, docs/mgcn.md).
  bool tanh_latent = true;
  /// Throws InvalidArgument naming the field.
  void validate() const;
  std::string to_json() const;
  /// Strict: unknown keys, wrong types or invalid values throw FormatError naming `what`.
  static MGCNConfig from_json(const std::string& text, const std::string& what);
};

/// Options of MGCN::train.
/// The defaults are the schedule docs/mgcn.md documents for VOCASET (8,192 frames x 8
/// epochs = 2,048 steps of 32 frames, about 1.5 minutes on 2 cores).
struct MGCNTrainOptions {
  int epochs = 8;
  int batch = 32;                 ///< frames per Adam step
  double learning_rate = 3e-3;
  double lr_decay = 0.8;          ///< learning rate multiplied by this after every epoch
  double beta1 = 0.9, beta2 = 0.999, adam_eps = 1e-8;
  uint64_t seed = 0;              ///< shuffling (the weights are seeded at construction)
  /// > 0: train on this many frames, evenly spaced over the input (frame j * F / max_frames);
  /// 0: every frame.
  int64_t max_frames = 8192;
  int threads = 0;                ///< 0: OpenMP default; results depend on the thread count
  int progress_every = 10;        ///< steps between progress calls
  void validate() const;
};

/// Frames given to train/encode: (F, N, 3) vertices or displacements, not owned.
/// With templates, the displacement of frame i is data[i] - templates[template_index[i]]
/// (template_index may be null when there is one template); otherwise data already
/// holds displacements. Frames are read on demand (a memory-mapped array is never
/// copied whole).
struct FrameSource {
  int64_t frames = 0;
  const float* data = nullptr;
  const float* templates = nullptr;   ///< (T, N, 3) or null
  int num_templates = 0;
  const int32_t* template_index = nullptr;  ///< (F) in [0, T), or null (T must be 1)
  /// Writes the displacement of frame i, N*3 floats.
  void displacement(int64_t i, int64_t n3, float* out) const;
  void validate(int64_t vertices) const;
};

struct MGCNProgress {
  int epoch = 0, epochs = 0;
  int64_t step = 0, steps_per_epoch = 0;
  double loss = 0;        ///< mean training loss of this epoch so far (normalised units)
  bool epoch_end = false;
  double seconds = 0;     ///< since train() started
};
using MGCNProgressFn = std::function<void(const MGCNProgress&)>;

/// Parameter tensors of an MGCN in one flat buffer (16-float aligned offsets).
class MGCNLayout {
 public:
  MGCNLayout(const MGCNConfig& c, const std::vector<int>& level_sizes);
  const std::vector<ParamInfo>& tensors() const { return info_; }
  int64_t total() const { return total_; }
  // Offsets used by the network (indices into tensors()).
  std::vector<std::vector<int>> enc_w, enc_b;  ///< [column][level]
  int fusion = -1, enc_fc_w = -1, enc_fc_b = -1, dec_fc_w = -1, dec_fc_b = -1;
  std::vector<int> dec_w, dec_b;  ///< [level]
  std::vector<int> enc_in, dec_in, dec_out;  ///< channels entering encoder/decoder conv l, leaving decoder conv l
  int flat = 0;  ///< N_L * f_{L-1}

 private:
  int add(const std::string& name, std::vector<int64_t> shape);
  std::vector<ParamInfo> info_;
  int64_t total_ = 0;
};

/// Forward/backward buffers for a batch of up to `capacity` frames.
template <typename T>
struct MGCNActs {
  int capacity = 0, use = -1;
  AVec<T> x;                                   ///< (N_0, B, 3) normalised input
  AVec<T> col0, tmp0;                          ///< (N_0, B, K_max, 3) level-0 basis shared by the columns, scratch
  std::vector<std::vector<AVec<T>>> col, a, h;  ///< [column][level]: cheb basis (empty at level 0), relu out, pooled
  AVec<T> z, zf, r, gf;                        ///< (N_L,B,F), (B,N_L*F), (B,latent), (B,N_L*F)
  AVec<T> g;                                   ///< (N_L, B, F) decoder input
  std::vector<AVec<T>> u, col_dec, out;        ///< decoder [level]: upsampled in, basis, conv out
  AVec<T> dA, dB, dcol, dz, dzf, dr, dgf;      ///< gradient scratch
};

/// The MGCN's maths on a flat parameter buffer (float for use, double for checks).
template <typename T>
class MGCNNet {
 public:
  MGCNNet(const MGCNConfig& config, const mesh::MeshHierarchy& hierarchy);
  const MGCNConfig& config() const { return cfg_; }
  const MGCNLayout& layout() const { return *layout_; }
  int vertices() const { return sizes_[0]; }
  const std::vector<int>& sizes() const { return sizes_; }

  /// Glorot-uniform weights (optim/init.h; fan_in = K*C_in for convolutions), zero
  /// biases, alpha = 0 (softmax) or 1/C (plain), from `seed`.
  void init_params(uint64_t seed, T* params) const;
  /// What a buffer set is for: encode only, decode only, or training (everything).
  enum class Use { Encode, Decode, Train };
  /// Sizes `act` for `batch` frames (no-op when it is large enough for that use).
  void resize(MGCNActs<T>& act, int batch, Use use = Use::Train) const;

  /// x (N_0, B, 3) normalised frames, vertex-major -> act.r (B, latent).
  void encode(const T* params, int batch, const T* x, MGCNActs<T>& act) const;
  /// r (B, latent) -> act.out[0] (N_0, B, 3) reconstruction.
  void decode(const T* params, int batch, const T* r, MGCNActs<T>& act) const;
  /// Forward, loss sum((y - x)^2) * loss_scale, and its gradient ADDED into grads.
  /// Returns the unscaled sum of squares.
  double loss_and_grad(const T* params, int batch, const T* x, T loss_scale, MGCNActs<T>& act,
                       T* grads) const;

 private:
  MGCNConfig cfg_;
  std::shared_ptr<const MGCNLayout> layout_;
  std::vector<int> sizes_;
  std::vector<layers::Csr<T>> lap_, down_, down_t_, up_, up_t_;
};

/// Vertex-major <-> frame-major: (B, N, C) -> (N, B, C) and back.
template <typename T>
void frames_to_vertex_major(int batch, int n, int c, const T* in, T* out);
template <typename T>
void vertex_major_to_frames(int batch, int n, int c, const T* in, T* out);

/// A trained (or fresh) MGCN: hierarchy, normalisation, weights, Adam state.
class MGCN {
 public:
  /// Seeded fresh weights on `hierarchy` (which needs config.filters.size() + 1 levels).
  MGCN(MGCNConfig config, mesh::MeshHierarchy hierarchy, uint64_t seed = 0);
  /// Strict loader: FormatError "<path>: <problem>" for anything not written by save().
  static MGCN load(const std::string& path);
  /// Atomic write (safetensors, format "gdpnet-mgcn").
  void save(const std::string& path) const;

  /// Trains on the frames of `src` (a subsample with opt.max_frames). The first call
  /// fixes the normalisation (per-vertex mean, one global scale) from those frames.
  /// Returns the mean loss of every epoch (normalised units). Cancelled on cancel().
  std::vector<double> train(const FrameSource& src, const MGCNTrainOptions& opt,
                            const MGCNProgressFn& progress = nullptr, const CancelFn& cancel = nullptr);
  /// r_hat of every frame: out (F, latent). Chunks of `chunk` frames over `threads`
  /// OpenMP threads (0: default); results do not depend on the thread count. Small
  /// chunks keep the level-0 buffers in cache: 8 encodes ~1.5x faster than 32.
  void encode(const FrameSource& src, float* out, int threads = 0, int chunk = 8,
              const ProgressFn& progress = nullptr, const CancelFn& cancel = nullptr) const;
  /// Displacements (F, N, 3) from latents (F, latent).
  void decode(int64_t frames, const float* latents, float* out, int threads = 0) const;

  const MGCNConfig& config() const { return net_->config(); }
  const mesh::MeshHierarchy& hierarchy() const { return hier_; }
  const AVec<float>& params() const { return params_; }
  AVec<float>& params() { return params_; }
  const AVec<float>& norm_mean() const { return mean_; }
  float norm_scale() const { return scale_; }
  bool normalised() const { return normalised_; }
  int64_t steps() const { return steps_; }
  /// Softmax (or plain) fusion weights of the encoder columns.
  std::vector<float> fusion_weights() const;

 private:
  void compute_normalisation(const FrameSource& src, const std::vector<int64_t>& frames);
  mesh::MeshHierarchy hier_;
  std::shared_ptr<MGCNNet<float>> net_;
  AVec<float> params_;
  optim::Adam adam_;
  AVec<float> mean_;  // (N, 3)
  float scale_ = 1.f;
  bool normalised_ = false;
  int64_t steps_ = 0;
};

}  // namespace gdpnet
