#include "gdpnet/model/model.h"

#include "gdpnet/model/safetensors.h"
#include "param_io.h"

#include <nlohmann/json.hpp>
#include <omp.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <set>

namespace gdpnet {

using nlohmann::json;

namespace {
constexpr const char* kFormatName = "gdpnet-model";

void check_norm(const FeatureNorm& n, int d, const std::string& what) {
  if (int(n.mean.size()) != d || int(n.std.size()) != d)
    throw InvalidArgument(what + ": feature normalisation has " + std::to_string(n.mean.size()) +
                          " means and " + std::to_string(n.std.size()) + " stds, expected " +
                          std::to_string(d) + " (feature_dim)");
  for (int i = 0; i < d; ++i)
    if (!std::isfinite(n.mean[size_t(i)]) || !(n.std[size_t(i)] > 0) || !std::isfinite(n.std[size_t(i)]))
      throw InvalidArgument(what + ": feature normalisation entry " + std::to_string(i) +
                            " is not finite or its std is not positive");
}

}  // namespace

namespace detail {

std::string shape_str(const std::vector<int64_t>& s) {
  std::string out = "[";
  for (size_t i = 0; i < s.size(); ++i) out += (i ? ", " : "") + std::to_string(s[i]);
  return out + "]";
}

namespace {
std::vector<ParamInfo> present_tensors(const ParamLayout& layout) {
  std::vector<ParamInfo> out;
  for (int i : layout.present()) out.push_back(layout[i]);
  return out;
}
}  // namespace

void put_params(st::File& f, const ParamLayout& layout, const std::string& prefix, const float* buf) {
  put_params(f, present_tensors(layout), prefix, buf);
}

void take_params(const st::File& f, const ParamLayout& layout, const std::string& prefix, float* buf,
                 const std::string& what) {
  take_params(f, present_tensors(layout), prefix, buf, what);
}

// The tensor of parameter p in f, its shape checked against the layout's.
static const st::Tensor& find_param(const st::File& f, const ParamInfo& p, const std::string& prefix,
                                    const std::string& what) {
  const std::string name = prefix + p.name;
  auto it = f.tensors.find(name);
  if (it == f.tensors.end()) throw FormatError(what + ": tensor '" + name + "' is missing");
  if (it->second.shape != p.shape)
    throw FormatError(what + ": tensor '" + name + "' has shape " + shape_str(it->second.shape) +
                      ", the config needs " + shape_str(p.shape));
  return it->second;
}

void check_params(const st::File& f, const ParamLayout& layout, const std::string& prefix,
                  const std::string& what) {
  for (int i : layout.present()) (void)find_param(f, layout[i], prefix, what);
}

void put_params(st::File& f, const std::vector<ParamInfo>& tensors, const std::string& prefix, const float* buf) {
  for (const ParamInfo& p : tensors)
    f.tensors[prefix + p.name] = st::Tensor{p.shape, std::vector<float>(buf + p.offset, buf + p.offset + p.size)};
}

void take_params(const st::File& f, const std::vector<ParamInfo>& tensors, const std::string& prefix, float* buf,
                 const std::string& what) {
  for (const ParamInfo& p : tensors) {
    const st::Tensor& t = find_param(f, p, prefix, what);
    std::copy(t.data.begin(), t.data.end(), buf + p.offset);
  }
}

const std::string& meta_field(const st::File& f, const char* key, const std::string& what,
                              const char* kind) {
  auto it = f.metadata.find(key);
  if (it == f.metadata.end())
    throw FormatError(what + ": not a GDPnet " + kind + " (metadata '" + key + "' is missing)");
  return it->second;
}

void put_norm(st::File& f, const FeatureNorm& norm) {
  const int64_t d = int64_t(norm.mean.size());
  f.tensors["norm.mean"] = st::Tensor{{d}, norm.mean};
  f.tensors["norm.std"] = st::Tensor{{d}, norm.std};
}

FeatureNorm take_norm(const st::File& f, int feature_dim, const std::string& what) {
  FeatureNorm norm;
  for (const char* key : {"norm.mean", "norm.std"}) {
    auto it = f.tensors.find(key);
    if (it == f.tensors.end()) throw FormatError(what + ": tensor '" + key + "' is missing");
    if (it->second.shape != std::vector<int64_t>{feature_dim})
      throw FormatError(what + ": tensor '" + key + "' has shape " + shape_str(it->second.shape) +
                        ", expected [" + std::to_string(feature_dim) + "]");
    (std::string(key) == "norm.mean" ? norm.mean : norm.std) = it->second.data;
  }
  return norm;
}

}  // namespace detail

using detail::shape_str;

Model::Model(ModelConfig config, std::vector<std::string> names, FeatureNorm norm,
             std::vector<float> params, std::map<std::string, std::string> extra)
    : net_(config), names_(std::move(names)), norm_(std::move(norm)), params_(params.begin(), params.end()),
      extra_(std::move(extra)) {
  const ModelConfig& c = net_.config();
  require(int64_t(params_.size()) == net_.layout().total(),
          "model: " + std::to_string(params_.size()) + " parameters given, the config needs " +
              std::to_string(net_.layout().total()));
  require(int(names_.size()) == c.num_identities,
          "model: " + std::to_string(names_.size()) + " identity names for " +
              std::to_string(c.num_identities) + " identities");
  std::set<std::string> unique(names_.begin(), names_.end());
  require(unique.size() == names_.size(), "model: identity names must be unique");
  for (const auto& n : names_) require(!n.empty(), "model: an identity name is empty");
  check_norm(norm_, c.feature_dim, "model");
}

const float* Model::basis() const { return params_.data() + layout()[ParamLayout::kOutW].offset; }
const float* Model::bias() const { return params_.data() + layout()[ParamLayout::kOutB].offset; }

std::vector<float> Model::style_from_index(int index) const {
  const int s = config().num_identities;
  require(index >= 0 && index < s, "style index " + std::to_string(index) +
                                       " is out of range: the model has " + std::to_string(s) +
                                       " identities (0.." + std::to_string(s - 1) + ")");
  std::vector<float> w(size_t(s), 0.f);
  w[size_t(index)] = 1.f;
  return w;
}

std::vector<float> Model::mean_style() const {
  const int s = config().num_identities;
  return std::vector<float>(size_t(s), float(1.0 / s));
}

std::vector<float> Model::style_from_name(const std::string& name) const {
  for (size_t i = 0; i < names_.size(); ++i)
    if (names_[i] == name) return style_from_index(int(i));
  std::string all;
  for (const auto& n : names_) all += (all.empty() ? "" : ", ") + n;
  throw InvalidArgument("unknown style '" + name + "'; the model's identities are: " + all);
}

std::vector<float> Model::normalize_style(const std::vector<float>& w) const {
  const int s = config().num_identities;
  require(int(w.size()) == s, "style has " + std::to_string(w.size()) +
                                  " weights, the model has " + std::to_string(s) + " identities");
  double sum = 0;
  for (size_t i = 0; i < w.size(); ++i) {
    require(std::isfinite(w[i]) && w[i] >= 0,
            "style weight " + std::to_string(i) + " must be finite and non-negative");
    sum += w[i];
  }
  require(sum > 0, "style weights sum to zero: give at least one positive weight");
  std::vector<float> out(w.size());
  for (size_t i = 0; i < w.size(); ++i) out[i] = float(w[i] / sum);
  return out;
}

template <typename Sink>
void Model::run_chunks(int64_t frames, const float* features, const float* style,
                       const PredictOptions& opt, Sink&& sink) const {
  const ModelConfig& c = config();
  require(frames >= 0, "frame count must be >= 0");
  require(opt.chunk_frames >= 1, "chunk_frames must be >= 1");
  if (frames == 0) return;
  const std::vector<float> st = normalize_style(std::vector<float>(style, style + c.num_identities));
  const int64_t per_frame = int64_t(c.window) * c.feature_dim;
  for (int64_t i = 0; i < frames * per_frame; ++i)
    if (!std::isfinite(features[i]))
      throw InvalidArgument("features contain a non-finite value (NaN or Inf) at frame " +
                            std::to_string(i / per_frame));
  const int threads = std::max(1, opt.threads > 0 ? opt.threads : omp_get_max_threads());
  // About four chunks per thread (at least 32 frames each), handed out dynamically, so a
  // thread that loses its core to another process delays only a small share.
  const int64_t chunk = std::clamp<int64_t>((frames + 4 * threads - 1) / (4 * threads),
                                            std::min<int64_t>(32, opt.chunk_frames), opt.chunk_frames);
  const int64_t nchunks = (frames + chunk - 1) / chunk;
  // The callbacks run on the calling thread (OpenMP thread 0) only; thread 0 may get no
  // chunk of a short clip, so cancel is also asked before and after the parallel loop.
  if (opt.cancel && opt.cancel()) throw Cancelled("prediction cancelled");
  std::atomic<int64_t> done{0};
  std::atomic<bool> stop{false};
  std::exception_ptr error;
#pragma omp parallel num_threads(int(std::min<int64_t>(threads, nchunks)))
  {
    Activations<float> act;
    act.resize(c, layout(), int(chunk));
    AVec<float> style_rows(size_t(chunk) * c.num_identities);
    for (int64_t r = 0; r < chunk; ++r)
      std::copy(st.begin(), st.end(), style_rows.begin() + r * c.num_identities);
#pragma omp for schedule(dynamic, 1)
    for (int64_t ci = 0; ci < nchunks; ++ci) {
      if (stop.load()) continue;
      const int64_t begin = ci * chunk, n = std::min(chunk, frames - begin);
      net_.forward_coeffs(params_.data(), norm_, int(n), features + begin * per_frame,
                          style_rows.data(), act);
      sink(begin, n, act.c.data());
      done += n;
      if (omp_get_thread_num() == 0 && (opt.progress || opt.cancel)) {
        try {  // callbacks run on the calling thread only
          if (opt.progress) opt.progress(done.load(), frames);
          if (opt.cancel && opt.cancel()) stop = true;
        } catch (...) {
          error = std::current_exception();
          stop = true;
        }
      }
    }
  }
  if (error) std::rethrow_exception(error);
  if (stop || (opt.cancel && opt.cancel())) throw Cancelled("prediction cancelled");
  if (opt.progress) opt.progress(frames, frames);
}

void Model::predict_coefficients(int64_t frames, const float* features, const float* style,
                                 float* coeffs, const PredictOptions& opt) const {
  const int k = config().num_coeffs;
  run_chunks(frames, features, style, opt, [&](int64_t begin, int64_t n, const float* c) {
    std::copy(c, c + n * k, coeffs + begin * k);
  });
}

void Model::predict_vertices(int64_t frames, const float* features, const float* style,
                             const float* tmpl, float* vertices, const PredictOptions& opt) const {
  const int k = config().num_coeffs;
  const int64_t m = 3 * int64_t(config().num_vertices);
  for (int64_t i = 0; i < m; ++i)
    require(std::isfinite(tmpl[i]), "template vertex " + std::to_string(i / 3) +
                                        " has a non-finite coordinate");
  VecX<float> offset = CMapV<float>(tmpl, m) + CMapV<float>(bias(), m);  // template + bias
  CMapR<float> W(basis(), m, k);
  run_chunks(frames, features, style, opt, [&](int64_t begin, int64_t n, const float* c) {
    MapR<float> Y(vertices + begin * m, n, m);  // (n, 3N)
    Y.rowwise() = offset.transpose();
    Y.noalias() += CMapR<float>(c, n, k) * W.transpose();
  });
}

void Model::save(const std::string& path) const {
  st::File f;
  f.metadata["format"] = kFormatName;
  f.metadata["format_version"] = std::to_string(kModelFormatVersion);
  f.metadata["config"] = model_config_to_json(config());
  f.metadata["identities"] = json(names_).dump();
  f.metadata["feature_type"] = config().feature_type;
  f.metadata["fps"] = json(config().fps).dump();
  for (const auto& [k, v] : extra_) f.metadata["extra." + k] = v;
  detail::put_params(f, layout(), "", params_.data());
  detail::put_norm(f, norm_);
  st::write_file(path, f);
}

Model Model::load(const std::string& path) {
  st::File f = st::read_file(path);
  const std::string what = path;
  auto meta = [&](const char* key) -> const std::string& {
    return detail::meta_field(f, key, what, "model");
  };
  if (meta("format") != kFormatName)
    throw FormatError(what + ": not a GDPnet model (format is '" + meta("format") + "', expected '" +
                      kFormatName + "')");
  const std::string& ver = meta("format_version");
  int version = 0;
  try {
    size_t used = 0;
    version = std::stoi(ver, &used);
    if (used != ver.size()) version = 0;
  } catch (...) {
    version = 0;
  }
  if (version < 1) throw FormatError(what + ": format_version '" + ver + "' is not a positive integer");
  if (version > kModelFormatVersion)
    throw FormatError(what + ": format_version " + ver + " is newer than this gdpnet supports (" +
                      std::to_string(kModelFormatVersion) + "); update gdpnet");
  const ModelConfig cfg = model_config_from_json(meta("config"), what + ": metadata 'config'");
  if (meta("feature_type") != cfg.feature_type)
    throw FormatError(what + ": metadata feature_type '" + meta("feature_type") +
                      "' disagrees with the config's '" + cfg.feature_type + "'");
  std::vector<std::string> names;
  try {
    const json j = json::parse(meta("identities"));
    if (!j.is_array()) throw FormatError("");
    for (const auto& v : j) {
      if (!v.is_string()) throw FormatError("");
      names.push_back(v.get<std::string>());
    }
  } catch (const std::exception&) {
    throw FormatError(what + ": metadata 'identities' must be a JSON array of strings");
  }
  if (int(names.size()) != cfg.num_identities)
    throw FormatError(what + ": " + std::to_string(names.size()) + " identity names but the config has " +
                      std::to_string(cfg.num_identities) + " identities");
  const ParamLayout layout(cfg);
  // The config's sizes are checked against the file's tensors before they size anything.
  detail::check_params(f, layout, "", what);
  std::vector<float> params(size_t(layout.total()));
  detail::take_params(f, layout, "", params.data(), what);
  std::set<std::string> expected{"norm.mean", "norm.std"};
  for (int i : layout.present()) expected.insert(layout[i].name);
  for (const auto& [name, t] : f.tensors)
    if (!expected.count(name)) throw FormatError(what + ": unexpected tensor '" + name + "'");
  FeatureNorm norm = detail::take_norm(f, cfg.feature_dim, what);
  std::map<std::string, std::string> extra;
  for (const auto& [k, v] : f.metadata)
    if (k.rfind("extra.", 0) == 0) extra[k.substr(6)] = v;
  try {
    return Model(cfg, std::move(names), std::move(norm), std::move(params), std::move(extra));
  } catch (const InvalidArgument& e) {
    throw FormatError(what + ": " + e.what());
  }
}

}  // namespace gdpnet
