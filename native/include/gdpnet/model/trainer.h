// Training GDPnet on in-memory arrays (docs/spec.md §4): batches of consecutive-frame
// pairs, Adam, seeded per-epoch shuffling, validation per epoch, progress and cancel
// callbacks, atomic checkpoints, and resume that ends at the same weights as an
// uninterrupted run (same seed and threads).
#pragma once

#include "gdpnet/model/model.h"
#include "gdpnet/model/network.h"
#include "gdpnet/model/pca.h"
#include "gdpnet/optim/adam.h"

#include <memory>
#include <string>
#include <vector>

namespace gdpnet {

/// Views of one data split (not owned; must outlive the calls that use them).
struct TrainData {
  int64_t frames = 0;
  const float* features = nullptr;        ///< (F, W, D) feature windows
  const float* vertices = nullptr;        ///< (F, N, 3) ground-truth meshes
  int num_templates = 0;
  const float* templates = nullptr;       ///< (T, N, 3) one template per subject
  const int32_t* template_index = nullptr;  ///< (F) subject of each frame, in [0, T)
  const int32_t* identity = nullptr;      ///< (F) one-hot conditioning index, in [0, S)
  const uint8_t* sequence_start = nullptr;  ///< (F) 1 where a sequence begins (frame 0 always)
  const float* rhat = nullptr;            ///< (F, latent) geometry latents, or null
  /// (K, F, W, D) the same windows computed from K degraded renderings of the audio
  /// (noise augmentation), or null. Training draws each pair from one of the K copies
  /// with TrainConfig::augment_probability (the copy uniformly, both frames of the pair
  /// from the same copy).
  const float* features_augmented = nullptr;
  int augmented_copies = 1;               ///< K, the copies in features_augmented
};

/// Reported to the progress callback every TrainConfig::progress_every steps and at
/// the end of every epoch (then val_loss is set when there is validation data).
struct TrainProgress {
  int epoch = 0, epochs = 0;             ///< 0-based epoch, total epochs
  int64_t step = 0, steps_per_epoch = 0;  ///< steps done in this epoch
  int64_t global_step = 0;
  double loss = 0, position = 0, velocity = 0, constraint = 0;  ///< epoch means so far
  double val_loss = -1;                  ///< < 0 when not computed
  bool epoch_end = false;
  double seconds = 0;                    ///< wall time since run() started
};
using TrainProgressFn = std::function<void(const TrainProgress&)>;

/// One line of the training history.
struct EpochStats {
  int epoch = 0;
  double loss = 0, position = 0, velocity = 0, constraint = 0;
  double val_loss = -1, val_position = -1, val_velocity = -1;
  double seconds = 0;  ///< wall time of this epoch
};

class Trainer {
 public:
  /// A fresh trainer; call initialize() before run().
  Trainer(ModelConfig model, TrainConfig train, std::vector<std::string> identity_names);
  /// Reopens a checkpoint written by this class (FormatError if it cannot be read).
  /// `epochs_override` > 0 changes the total number of epochs (to train further).
  static std::unique_ptr<Trainer> resume(const std::string& checkpoint_path, int epochs_override = 0);
  ~Trainer();

  /// Feature statistics and the PCA basis from `train`, seeded weights. Validates the
  /// data (shapes, index ranges, finite values) with messages naming the frame.
  void initialize(const TrainData& train, const PcaConfig& pca = {}, const CancelFn& cancel = nullptr);

  /// Trains until the configured epochs are done or `cancel` returns true (then a
  /// checkpoint is written when a path is configured, and run returns false).
  bool run(const TrainData& train, const TrainData* validation = nullptr,
           const TrainProgressFn& progress = nullptr, const CancelFn& cancel = nullptr);

  /// One optimisation step on the pairs ending at frames `current` (P indices):
  /// forward, backward and Adam. Used by run() and the benchmark.
  LossTerms step(const TrainData& train, const int64_t* current, int pairs);

  /// Loss (L_r + lambda2 L_v, no constraint) averaged over every frame of `data`.
  EpochStats evaluate(const TrainData& data) const;

  /// The model as trained so far.
  Model model() const;
  void save_checkpoint(const std::string& path) const;

  const ModelConfig& model_config() const { return net_.config(); }
  const TrainConfig& train_config() const { return tc_; }
  const std::vector<EpochStats>& history() const { return history_; }
  int epoch() const { return epoch_; }
  int64_t global_step() const { return global_step_; }
  bool initialized() const { return initialized_; }
  const AVec<float>& params() const { return params_; }
  /// The training frames' mean squared displacement from their templates (m^2 for
  /// meshes in metres), set by initialize(); 1 before that or for motionless data.
  double data_scale() const { return data_scale_; }
  /// The eps Adam adds: adam_eps * data_scale() with adam_eps_relative, else adam_eps.
  float effective_adam_eps() const;

  /// Steps per epoch for a training set of `frames` frames.
  int64_t steps_per_epoch(int64_t frames) const;
  /// The seeded order in which epoch `epoch` visits the training frames.
  std::vector<int64_t> epoch_order(int epoch, int64_t frames) const;

 private:
  void validate_data(const TrainData& d, const char* what, bool need_rhat) const;
  /// Copies the rows of `frames` (2P) into batch buffers: features, one-hot style,
  /// template - y residual, and r_hat when `rhat` is not null.
  /// `source` (2P): 0 for the clean windows, k >= 1 for copy k - 1 of features_augmented.
  void gather(const TrainData& d, const std::vector<int64_t>& frames, const std::vector<uint8_t>& source,
              AVec<float>& features, AVec<float>& style, AVec<float>& residual, AVec<float>* rhat) const;
  struct Scratch;
  Network<float> net_;
  TrainConfig tc_;
  std::vector<std::string> names_;
  FeatureNorm norm_;
  double data_scale_ = 1.0;
  AVec<float> params_, grads_;
  std::vector<float> element_weight_;  // (3N) from lip_weight and lip_vertices; empty = all ones
  optim::Adam adam_;
  int epoch_ = 0;
  int64_t step_in_epoch_ = 0, global_step_ = 0;
  double sums_[4] = {0, 0, 0, 0};  // running sums of the current epoch's loss terms
  double epoch_seconds_ = 0;       // time already spent in the current epoch
  std::vector<EpochStats> history_;
  bool initialized_ = false;
  std::unique_ptr<Scratch> scratch_;
};

}  // namespace gdpnet
