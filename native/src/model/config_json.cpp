// JSON (de)serialisation of ModelConfig and TrainConfig, strict: unknown or mistyped
// fields are refused with a message naming them, so a lying file cannot slip through.
#include "gdpnet/common.h"
#include "gdpnet/model/model.h"

#include <nlohmann/json.hpp>

#include <limits>
#include <set>
#include <type_traits>

namespace gdpnet {

using nlohmann::json;

namespace {
json parse_object(const std::string& text, const std::string& what) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw FormatError(what + ": not valid JSON (" + e.what() + ")");
  }
  if (!j.is_object()) throw FormatError(what + ": expected a JSON object, found " + j.type_name());
  return j;
}

// Reads field `key` of `j` into `out` if present, checking its JSON type.
template <typename T>
void field(const json& j, const char* key, T& out, const std::string& what,
           std::set<std::string>& seen) {
  seen.insert(key);
  auto it = j.find(key);
  if (it == j.end()) return;
  bool ok;
  if constexpr (std::is_same_v<T, bool>) ok = it->is_boolean();
  else if constexpr (std::is_integral_v<T>) ok = it->is_number_integer();
  else if constexpr (std::is_floating_point_v<T>) ok = it->is_number();
  else ok = it->is_string();
  if (!ok)
    throw FormatError(what + ": field '" + key + "' has the wrong type (" + it->type_name() + ")");
  if constexpr (std::is_same_v<T, uint64_t>) {
    if (!it->is_number_unsigned())
      throw FormatError(what + ": field '" + key + "' must be a non-negative integer");
    out = it->get<uint64_t>();
  } else if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
    const auto v = it->get<int64_t>();
    if (v < int64_t(std::numeric_limits<T>::min()) || v > int64_t(std::numeric_limits<T>::max()))
      throw FormatError(what + ": field '" + key + "' = " + std::to_string(v) + " is out of range");
    out = T(v);
  } else {
    out = it->get<T>();
  }
}

void no_unknown(const json& j, const std::set<std::string>& seen, const std::string& what) {
  for (auto it = j.begin(); it != j.end(); ++it)
    if (!seen.count(it.key())) throw FormatError(what + ": unknown field '" + it.key() + "'");
}
}  // namespace

std::string model_config_to_json(const ModelConfig& c) {
  json j;
  j["num_vertices"] = c.num_vertices;
  j["window"] = c.window;
  j["feature_dim"] = c.feature_dim;
  j["num_identities"] = c.num_identities;
  j["filters"] = c.filters;
  j["latent"] = c.latent;
  j["decoder_hidden"] = c.decoder_hidden;
  j["num_coeffs"] = c.num_coeffs;
  j["dense"] = c.dense;
  j["attention"] = c.attention;
  j["feature_type"] = c.feature_type;
  j["fps"] = c.fps;
  return j.dump();
}

ModelConfig model_config_from_json(const std::string& text, const std::string& what) {
  const json j = parse_object(text, what);
  ModelConfig c;
  std::set<std::string> seen;
  field(j, "num_vertices", c.num_vertices, what, seen);
  field(j, "window", c.window, what, seen);
  field(j, "feature_dim", c.feature_dim, what, seen);
  field(j, "num_identities", c.num_identities, what, seen);
  field(j, "latent", c.latent, what, seen);
  field(j, "decoder_hidden", c.decoder_hidden, what, seen);
  field(j, "num_coeffs", c.num_coeffs, what, seen);
  field(j, "dense", c.dense, what, seen);
  field(j, "attention", c.attention, what, seen);
  field(j, "feature_type", c.feature_type, what, seen);
  field(j, "fps", c.fps, what, seen);
  seen.insert("filters");
  if (auto it = j.find("filters"); it != j.end()) {
    if (!it->is_array() || it->size() != 4)
      throw FormatError(what + ": field 'filters' must be an array of 4 integers");
    for (size_t i = 0; i < 4; ++i) {
      const json& v = (*it)[i];
      if (!v.is_number_integer() || v.get<int64_t>() < 1 || v.get<int64_t>() > 100000)
        throw FormatError(what + ": filters[" + std::to_string(i) + "] must be an integer in [1, 100000]");
      c.filters[i] = v.get<int>();
    }
  }
  no_unknown(j, seen, what);
  try {
    c.validate();
  } catch (const InvalidArgument& e) {
    throw FormatError(what + ": " + e.what());
  }
  return c;
}

std::string train_config_to_json(const TrainConfig& c) {
  json j;
  j["constraint"] = constraint_name(c.constraint);
  j["lambda1"] = c.lambda1;
  j["lambda2"] = c.lambda2;
  j["huber_xi"] = c.huber_xi;
  j["learning_rate"] = c.learning_rate;
  j["beta1"] = c.beta1;
  j["beta2"] = c.beta2;
  j["adam_eps"] = c.adam_eps;
  j["adam_eps_relative"] = c.adam_eps_relative;
  j["pairs_per_batch"] = c.pairs_per_batch;
  j["epochs"] = c.epochs;
  j["seed"] = c.seed;
  j["threads"] = c.threads;
  j["progress_every"] = c.progress_every;
  j["checkpoint_path"] = c.checkpoint_path;
  j["checkpoint_every_steps"] = c.checkpoint_every_steps;
  j["augment_probability"] = c.augment_probability;
  j["augment_copies"] = c.augment_copies;
  j["lip_weight"] = c.lip_weight;
  j["lip_vertices"] = c.lip_vertices;
  return j.dump();
}

TrainConfig train_config_from_json(const std::string& text, const std::string& what) {
  const json j = parse_object(text, what);
  TrainConfig c;
  std::set<std::string> seen;
  std::string constraint = constraint_name(c.constraint);
  field(j, "constraint", constraint, what, seen);
  field(j, "lambda1", c.lambda1, what, seen);
  field(j, "lambda2", c.lambda2, what, seen);
  field(j, "huber_xi", c.huber_xi, what, seen);
  field(j, "learning_rate", c.learning_rate, what, seen);
  field(j, "beta1", c.beta1, what, seen);
  field(j, "beta2", c.beta2, what, seen);
  field(j, "adam_eps", c.adam_eps, what, seen);
  field(j, "adam_eps_relative", c.adam_eps_relative, what, seen);
  field(j, "pairs_per_batch", c.pairs_per_batch, what, seen);
  field(j, "epochs", c.epochs, what, seen);
  field(j, "seed", c.seed, what, seen);
  field(j, "threads", c.threads, what, seen);
  field(j, "progress_every", c.progress_every, what, seen);
  field(j, "checkpoint_path", c.checkpoint_path, what, seen);
  field(j, "checkpoint_every_steps", c.checkpoint_every_steps, what, seen);
  field(j, "augment_probability", c.augment_probability, what, seen);  // absent in older files
  field(j, "augment_copies", c.augment_copies, what, seen);            // absent in older files (one copy)
  field(j, "lip_weight", c.lip_weight, what, seen);                    // absent in older files (1)
  seen.insert("lip_vertices");
  if (auto it = j.find("lip_vertices"); it != j.end()) {
    if (!it->is_array() || it->size() > 100000000)
      throw FormatError(what + ": field 'lip_vertices' must be an array of vertex indices");
    c.lip_vertices.clear();
    for (const json& v : *it) {
      if (!v.is_number_integer() || v.get<int64_t>() < 0 || v.get<int64_t>() > std::numeric_limits<int32_t>::max())
        throw FormatError(what + ": lip_vertices must hold vertex indices (integers >= 0)");
      c.lip_vertices.push_back(v.get<int32_t>());
    }
  }
  no_unknown(j, seen, what);
  try {
    c.constraint = parse_constraint(constraint);
    c.validate();
  } catch (const InvalidArgument& e) {
    throw FormatError(what + ": " + e.what());
  }
  return c;
}

}  // namespace gdpnet
