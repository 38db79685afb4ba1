// Typed configuration of the network and of training, with the paper's defaults.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace gdpnet {

/// Geometry constraint L_c between the audio latent r and the geometry latent r_hat.
enum class Constraint {
  None,            ///< no geometry guidance (variants a, and d/e/f without it)
  Huber,           ///< mean Huber(r - r_hat), xi = TrainConfig::huber_xi
  HSIC,            ///< -HSIC(K_r, K_rhat), biased estimator, Gaussian kernels
  NormalizedHSIC,  ///< 1 - HSIC(K1,K2) / sqrt(HSIC(K1,K1) HSIC(K2,K2))
};

const char* constraint_name(Constraint c);
/// Parses "none", "huber", "hsic", "nhsic" (also "normalized_hsic"); throws InvalidArgument.
Constraint parse_constraint(const std::string& s);

/// Network architecture (docs/spec.md §2). Stored in every model file.
struct ModelConfig {
  int num_vertices = 5023;          ///< N; the output has 3N values per frame
  int window = 16;                  ///< W, time steps per feature window (must be 16)
  int feature_dim = 29;             ///< D, 29 for DeepSpeech logits
  int num_identities = 8;           ///< S, one-hot size (training subjects)
  std::array<int, 4> filters{32, 32, 64, 64};  ///< encoder conv filters
  int latent = 64;                  ///< size of r (= size of the geometry latent r_hat)
  int decoder_hidden = 128;         ///< first decoder FC
  int num_coeffs = 50;              ///< second decoder FC = number of PCA basis columns
  bool dense = true;                ///< dense connections in the encoder
  bool attention = true;            ///< squeeze-excitation on the 50-vector
  std::string feature_type = "deepspeech";  ///< feature type id (see features docs)
  double fps = 60.0;                ///< frame rate of windows and of predicted frames

  /// Hidden size of the attention bottleneck (C/2 in the paper).
  int attention_hidden() const { return num_coeffs / 2; }
  /// Channels entering the first conv: features plus the tiled one-hot.
  int input_channels() const { return feature_dim + num_identities; }
  /// Throws InvalidArgument naming the first inconsistent field.
  void validate() const;
};

/// Training hyper-parameters (docs/spec.md §4).
struct TrainConfig {
  Constraint constraint = Constraint::HSIC;
  float lambda1 = 0.1f;        ///< weight of L_c
  float lambda2 = 10.0f;       ///< weight of the velocity loss
  float huber_xi = 1.0f;
  float learning_rate = 1e-4f;
  float beta1 = 0.9f, beta2 = 0.999f, adam_eps = 1e-8f;
  /// true: adam_eps is relative to the data's scale: Adam adds adam_eps * s, where s is
  /// the training frames' mean squared displacement from their templates (the L_r of
  /// predicting the template; Trainer::data_scale()). That is Adam on L / s, a loss of
  /// order one: eps then stays far below the gradients whatever the meshes' unit or
  /// motion size (optim::scaled_eps). false: eps absolute, docs/spec.md §4 taken
  /// literally; with meshes in metres and mouth-only motion (s ~ 1e-6 m^2) 1e-8 is above
  /// most gradients and damps every layer that only the reconstruction trains
  /// (docs/evaluation.md). Checkpoints without this field resume with false.
  bool adam_eps_relative = true;
  int pairs_per_batch = 64;    ///< a batch is this many (previous, current) frame pairs
  int epochs = 50;
  uint64_t seed = 0;           ///< weights init and per-epoch shuffling
  int threads = 0;             ///< 0 = all cores; same seed and threads give identical weights
  int progress_every = 10;     ///< steps between progress callbacks
  std::string checkpoint_path;  ///< empty = no checkpoints; written atomically after each epoch
  int checkpoint_every_steps = 0;  ///< >0: also checkpoint every this many steps
  /// Probability that a training pair takes its windows from TrainData::features_augmented
  /// (when given): seeded by (seed, step, frame), so runs repeat exactly.
  float augment_probability = 0.5f;
  /// Degraded copies per sentence that the training data must hold
  /// (TrainData::augmented_copies); each augmented pair picks one uniformly.
  int augment_copies = 1;
  /// Weight of the lip vertices' errors in L_r and L_v (1 = every vertex alike, as
  /// docs/spec.md §4): each of `lip_vertices` counts lip_weight times, the normalisation
  /// stays the vertex count. Beyond the paper: the lip gap is a difference of two small
  /// regions, so an unweighted loss lets the lips stay half open at short closures
  /// (docs/evaluation.md). Validation losses are unweighted. Absent in older files: 1.
  float lip_weight = 1.0f;
  std::vector<int32_t> lip_vertices;  ///< vertex indices that lip_weight applies to
  void validate() const;
};

/// The paper's ablation variants (Table 1): sets dense/attention/constraint.
///   a: none (= VOCA)   b: HSIC   c: Huber   d: HSIC+dense   e: HSIC+attention   f: all (GDPnet)
void apply_variant(char variant, ModelConfig& model, TrainConfig& train);

}  // namespace gdpnet
