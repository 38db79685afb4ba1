// A trained GDPnet: immutable weights plus what is needed to use them (config,
// identity names, feature normalisation), inference, and the model file.
//
// Thread safety: every method is const and keeps its scratch buffers local, so one
// loaded Model can serve concurrent predict calls from many threads.
#pragma once

#include "gdpnet/common.h"
#include "gdpnet/model/config.h"
#include "gdpnet/model/network.h"

#include <map>
#include <string>
#include <vector>

namespace gdpnet {

/// Version of the model file layout written by this build; files with a higher
/// version are refused with a message asking for a newer gdpnet.
constexpr int kModelFormatVersion = 1;

/// Options of a predict call.
struct PredictOptions {
  int threads = 0;            ///< 0 = OpenMP default (all cores)
  int64_t chunk_frames = 512; ///< frames processed at a time (bounds the scratch memory)
  ProgressFn progress;        ///< called after each chunk (null: silent)
  CancelFn cancel;            ///< polled between chunks; true throws gdpnet::Cancelled
};

class Model {
 public:
  /// Assembles a model; checks every size against the config (InvalidArgument).
  Model(ModelConfig config, std::vector<std::string> identity_names, FeatureNorm norm,
        std::vector<float> params, std::map<std::string, std::string> extra_metadata = {});

  /// Loads and validates a model file (see docs/model-format.md). Throws FormatError
  /// naming the problem for a missing, truncated, corrupted or inconsistent file.
  static Model load(const std::string& path);
  /// Writes the model atomically (an existing file is replaced only on success).
  void save(const std::string& path) const;

  const ModelConfig& config() const { return net_.config(); }
  const ParamLayout& layout() const { return net_.layout(); }
  const std::vector<std::string>& identity_names() const { return names_; }
  const FeatureNorm& feature_norm() const { return norm_; }
  const AVec<float>& params() const { return params_; }
  /// Free-form metadata kept in the file (training summary and so on).
  const std::map<std::string, std::string>& extra_metadata() const { return extra_; }

  /// Final layer as the bake uses it: vertices = template + bias + basis * c.
  const float* basis() const;  ///< (3N, K) row-major
  const float* bias() const;   ///< (3N)

  /// Style weights (S) for identity `index`: a one-hot. Throws InvalidArgument.
  std::vector<float> style_from_index(int index) const;
  /// The mean style (S): equal weights 1/S over the identities, the neutral style for a
  /// face that none of the identities is.
  std::vector<float> mean_style() const;
  /// Style weights (S) for an identity name. Throws InvalidArgument listing the names.
  std::vector<float> style_from_name(const std::string& name) const;
  /// Validates a style mix: S finite, non-negative weights with a positive sum;
  /// returns it scaled to sum 1.
  std::vector<float> normalize_style(const std::vector<float>& weights) const;

  /// features (F, W, D) -> coeffs (F, K). style: (S) weights used for every frame.
  void predict_coefficients(int64_t frames, const float* features, const float* style,
                            float* coeffs, const PredictOptions& opt = {}) const;
  /// features (F, W, D), template (N, 3) -> vertices (F, N, 3) = template + bias + basis c.
  void predict_vertices(int64_t frames, const float* features, const float* style,
                        const float* template_vertices, float* vertices,
                        const PredictOptions& opt = {}) const;

 private:
  template <typename Sink>
  void run_chunks(int64_t frames, const float* features, const float* style,
                  const PredictOptions& opt, Sink&& sink) const;
  Network<float> net_;
  std::vector<std::string> names_;
  FeatureNorm norm_;
  AVec<float> params_;
  std::map<std::string, std::string> extra_;
};

/// JSON text of a config (all fields), and the inverse with full validation; `what`
/// names the source in error messages (FormatError).
std::string model_config_to_json(const ModelConfig& c);
ModelConfig model_config_from_json(const std::string& text, const std::string& what);
std::string train_config_to_json(const TrainConfig& c);
TrainConfig train_config_from_json(const std::string& text, const std::string& what);

}  // namespace gdpnet
