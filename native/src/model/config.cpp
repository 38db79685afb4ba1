#include "gdpnet/model/config.h"

#include "gdpnet/common.h"

#include <cmath>

namespace gdpnet {

const char* constraint_name(Constraint c) {
  switch (c) {
    case Constraint::None: return "none";
    case Constraint::Huber: return "huber";
    case Constraint::HSIC: return "hsic";
    case Constraint::NormalizedHSIC: return "nhsic";
  }
  return "none";
}

Constraint parse_constraint(const std::string& s) {
  if (s == "none") return Constraint::None;
  if (s == "huber") return Constraint::Huber;
  if (s == "hsic") return Constraint::HSIC;
  if (s == "nhsic" || s == "normalized_hsic") return Constraint::NormalizedHSIC;
  throw InvalidArgument("unknown constraint '" + s + "' (expected none, huber, hsic or nhsic)");
}

void ModelConfig::validate() const {
  auto positive = [](int v, const char* name) {
    require(v > 0, std::string("model config: ") + name + " must be positive, got " +
                       std::to_string(v));
  };
  positive(num_vertices, "num_vertices");
  positive(feature_dim, "feature_dim");
  positive(num_identities, "num_identities");
  positive(latent, "latent");
  positive(decoder_hidden, "decoder_hidden");
  positive(num_coeffs, "num_coeffs");
  for (int f : filters) positive(f, "filters[]");
  require(window == 16, "model config: window must be 16 (the encoder halves it four times), got " +
                            std::to_string(window));
  require(!attention || num_coeffs >= 2,
          "model config: attention needs num_coeffs >= 2, got " + std::to_string(num_coeffs));
  require(num_vertices <= 10'000'000, "model config: num_vertices " + std::to_string(num_vertices) +
                                          " is beyond any mesh this tool handles");
  require(feature_dim <= 100'000 && num_identities <= 100'000 && latent <= 100'000 &&
              decoder_hidden <= 100'000 && num_coeffs <= 100'000,
          "model config: a layer size is implausibly large");
  require(std::isfinite(fps) && fps > 0 && fps <= 1000,
          "model config: fps must be in (0, 1000], got " + std::to_string(fps));
  require(!feature_type.empty(), "model config: feature_type is empty");
}

void TrainConfig::validate() const {
  require(pairs_per_batch >= 1, "train config: pairs_per_batch must be >= 1");
  require(epochs >= 0, "train config: epochs must be >= 0");
  require(threads >= 0, "train config: threads must be >= 0");
  require(learning_rate > 0 && std::isfinite(learning_rate), "train config: learning_rate must be > 0");
  // Finite everywhere: a 1e300 in a JSON config would otherwise become inf in float.
  require(std::isfinite(lambda1) && std::isfinite(lambda2) && lambda1 >= 0 && lambda2 >= 0,
          "train config: lambda1 and lambda2 must be finite and >= 0");
  require(std::isfinite(huber_xi) && huber_xi > 0, "train config: huber_xi must be finite and > 0");
  require(beta1 >= 0 && beta1 < 1 && beta2 >= 0 && beta2 < 1 && std::isfinite(adam_eps) && adam_eps > 0,
          "train config: Adam betas must be in [0, 1) and eps finite and > 0");
  require(progress_every >= 1, "train config: progress_every must be >= 1");
  require(checkpoint_every_steps >= 0, "train config: checkpoint_every_steps must be >= 0");
  require(augment_probability >= 0 && augment_probability <= 1,
          "train config: augment_probability must be in [0, 1]");
  require(augment_copies >= 1 && augment_copies <= 255, "train config: augment_copies must be 1 to 255");
  require(std::isfinite(lip_weight) && lip_weight > 0 && lip_weight <= 1000,
          "train config: lip_weight must be in (0, 1000]");
  require(lip_weight == 1.0f || !lip_vertices.empty(),
          "train config: lip_weight is not 1 but lip_vertices is empty (which vertices are the lips?)");
  for (int32_t v : lip_vertices) require(v >= 0, "train config: lip_vertices must be >= 0");
}

void apply_variant(char v, ModelConfig& m, TrainConfig& t) {
  switch (v) {
    case 'a': m.dense = false; m.attention = false; t.constraint = Constraint::None; break;
    // HSIC variants use the normalised HSIC: on the synthetic corpus it gave 0.076 mm
    // validation error after 3 epochs where the plain HSIC gave 0.138 (variant a: 0.113);
    // see docs/evaluation.md. Constraint::HSIC remains available.
    case 'b': m.dense = false; m.attention = false; t.constraint = Constraint::NormalizedHSIC; break;
    case 'c': m.dense = false; m.attention = false; t.constraint = Constraint::Huber; break;
    case 'd': m.dense = true; m.attention = false; t.constraint = Constraint::NormalizedHSIC; break;
    case 'e': m.dense = false; m.attention = true; t.constraint = Constraint::NormalizedHSIC; break;
    case 'f': m.dense = true; m.attention = true; t.constraint = Constraint::NormalizedHSIC; break;
    default:
      throw InvalidArgument(std::string("unknown variant '") + v + "' (expected a, b, c, d, e or f)");
  }
}

}  // namespace gdpnet
