#include "gdpnet/model/trainer.h"

#include "gdpnet/layers/recon_loss.h"
#include "gdpnet/model/parallel.h"
#include "gdpnet/model/safetensors.h"
#include "param_io.h"

#include <nlohmann/json.hpp>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

namespace gdpnet {

using nlohmann::json;

namespace {
constexpr const char* kCheckpointFormat = "gdpnet-checkpoint";
constexpr int kCheckpointVersion = 1;

/// The calling thread's OpenMP thread count for the scope (0 keeps it), restored at its end.
class ThreadScope {
 public:
  explicit ThreadScope(int n) : prev_(omp_get_max_threads()) {
    if (n > 0) omp_set_num_threads(n);
  }
  ~ThreadScope() { omp_set_num_threads(prev_); }

 private:
  int prev_;
};

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// First index in [0, n) for which bad(i) holds, or -1; parallel, deterministic.
template <typename F>
int64_t first_bad(int64_t n, F bad) {
  int64_t first = n;
#pragma omp parallel for reduction(min : first) schedule(dynamic, 1024) if (n > 4096)
  for (int64_t i = 0; i < n; ++i)
    if (bad(i) && i < first) first = i;
  return first == n ? -1 : first;
}

json stats_to_json(const EpochStats& s) {
  return json{{"epoch", s.epoch}, {"loss", s.loss}, {"position", s.position},
              {"velocity", s.velocity}, {"constraint", s.constraint}, {"val_loss", s.val_loss},
              {"val_position", s.val_position}, {"val_velocity", s.val_velocity},
              {"seconds", s.seconds}};
}

/// Counter `key` of a checkpoint's state JSON: it must be a JSON integer in T's range.
/// nlohmann's get<int>() would convert a float such as 1e30 with undefined behaviour
/// and wrap an out-of-range integer. Throws FormatError naming the key.
template <typename T>
T state_int(const json& j, const char* key) {
  const json& v = j.at(key);
  const bool fits = v.is_number_unsigned() ? v.get<uint64_t>() <= uint64_t(std::numeric_limits<T>::max())
                    : v.is_number_integer() ? v.get<int64_t>() >= int64_t(std::numeric_limits<T>::min()) &&
                                                  v.get<int64_t>() <= int64_t(std::numeric_limits<T>::max())
                                            : false;
  if (!fits) throw FormatError(std::string("'") + key + "' must be an integer in range, found " + v.dump().substr(0, 40));
  return v.is_number_unsigned() ? T(v.get<uint64_t>()) : T(v.get<int64_t>());
}

EpochStats stats_from_json(const json& j) {
  EpochStats s;
  s.epoch = state_int<int>(j, "epoch");
  s.loss = j.at("loss").get<double>();
  s.position = j.at("position").get<double>();
  s.velocity = j.at("velocity").get<double>();
  s.constraint = j.at("constraint").get<double>();
  s.val_loss = j.at("val_loss").get<double>();
  s.val_position = j.at("val_position").get<double>();
  s.val_velocity = j.at("val_velocity").get<double>();
  s.seconds = j.at("seconds").get<double>();
  return s;
}
}  // namespace

struct Trainer::Scratch {
  AVec<float> features, style, residual, rhat;
  Activations<float> act;
};

Trainer::Trainer(ModelConfig model, TrainConfig train, std::vector<std::string> names)
    : net_(model), tc_(std::move(train)), names_(std::move(names)), scratch_(new Scratch) {
  tc_.validate();
  require(int(names_.size()) == model.num_identities,
          "trainer: " + std::to_string(names_.size()) + " identity names for " +
              std::to_string(model.num_identities) + " identities");
  const size_t n = size_t(net_.layout().total());
  params_.assign(n, 0.f);
  grads_.assign(n, 0.f);
  adam_ = optim::Adam(n);
  if (tc_.lip_weight != 1.0f) {
    element_weight_.assign(size_t(3) * size_t(model.num_vertices), 1.0f);
    for (int32_t v : tc_.lip_vertices) {
      require(v < model.num_vertices, "train config: lip vertex " + std::to_string(v) + " is not below the " +
                                          std::to_string(model.num_vertices) + " vertices");
      for (int k = 0; k < 3; ++k) element_weight_[size_t(3) * size_t(v) + size_t(k)] = tc_.lip_weight;
    }
  }
}

Trainer::~Trainer() = default;

int64_t Trainer::steps_per_epoch(int64_t frames) const {
  return std::max<int64_t>(1, frames / tc_.pairs_per_batch);
}

std::vector<int64_t> Trainer::epoch_order(int epoch, int64_t frames) const {
  std::vector<int64_t> order(static_cast<size_t>(frames));
  for (int64_t i = 0; i < frames; ++i) order[size_t(i)] = i;
  std::mt19937_64 rng(splitmix64(tc_.seed ^ splitmix64(uint64_t(epoch) + 1)));
  for (int64_t i = frames - 1; i > 0; --i) {  // Fisher-Yates with the engine's raw output
    const int64_t j = int64_t(rng() % uint64_t(i + 1));
    std::swap(order[size_t(i)], order[size_t(j)]);
  }
  return order;
}

void Trainer::validate_data(const TrainData& d, const char* what, bool need_rhat) const {
  const ModelConfig& c = net_.config();
  const std::string w = what;
  require(d.frames >= 1, w + ": no frames");
  require(d.features && d.vertices && d.templates && d.template_index && d.identity,
          w + ": features, vertices, templates, template_index and identity are required");
  require(d.num_templates >= 1, w + ": no templates");
  require(!need_rhat || d.rhat, w + ": the " + std::string(constraint_name(tc_.constraint)) +
                                    " constraint needs r_hat (F, " + std::to_string(c.latent) +
                                    ") for every frame");
  const int64_t bad_t = first_bad(d.frames, [&](int64_t i) {
    return d.template_index[i] < 0 || d.template_index[i] >= d.num_templates;
  });
  require(bad_t < 0, w + ": template_index of frame " + std::to_string(bad_t) + " is " +
                         (bad_t >= 0 ? std::to_string(d.template_index[bad_t]) : "") +
                         ", expected 0.." + std::to_string(d.num_templates - 1));
  const int64_t bad_i = first_bad(d.frames, [&](int64_t i) {
    return d.identity[i] < 0 || d.identity[i] >= c.num_identities;
  });
  require(bad_i < 0, w + ": identity of frame " + std::to_string(bad_i) + " is " +
                         (bad_i >= 0 ? std::to_string(d.identity[bad_i]) : "") + ", expected 0.." +
                         std::to_string(c.num_identities - 1));
  const int64_t fw = int64_t(c.window) * c.feature_dim, m = 3 * int64_t(c.num_vertices);
  auto finite_row = [](const float* p, int64_t n) {
    for (int64_t j = 0; j < n; ++j)
      if (!std::isfinite(p[j])) return false;
    return true;
  };
  int64_t bad = first_bad(d.frames, [&](int64_t i) { return !finite_row(d.features + i * fw, fw); });
  require(bad < 0, w + ": features of frame " + std::to_string(bad) + " contain NaN or Inf");
  if (d.features_augmented) {
    require(d.augmented_copies == tc_.augment_copies,
            w + ": features_augmented holds " + std::to_string(d.augmented_copies) +
                " degraded cop" + (d.augmented_copies == 1 ? "y" : "ies") + ", the train config asks for " +
                std::to_string(tc_.augment_copies) + " (TrainConfig::augment_copies)");
    for (int k = 0; k < d.augmented_copies; ++k) {
      const float* copy = d.features_augmented + int64_t(k) * d.frames * fw;
      bad = first_bad(d.frames, [&](int64_t i) { return !finite_row(copy + i * fw, fw); });
      require(bad < 0, w + ": augmented features of frame " + std::to_string(bad) +
                           (d.augmented_copies > 1 ? " (copy " + std::to_string(k) + ")" : std::string()) +
                           " contain NaN or Inf");
    }
  }
  bad = first_bad(d.frames, [&](int64_t i) { return !finite_row(d.vertices + i * m, m); });
  require(bad < 0, w + ": vertices of frame " + std::to_string(bad) + " contain NaN or Inf");
  bad = first_bad(d.num_templates, [&](int64_t i) { return !finite_row(d.templates + i * m, m); });
  require(bad < 0, w + ": template " + std::to_string(bad) + " contains NaN or Inf");
  if (need_rhat) {
    bad = first_bad(d.frames, [&](int64_t i) { return !finite_row(d.rhat + i * c.latent, c.latent); });
    require(bad < 0, w + ": r_hat of frame " + std::to_string(bad) + " contains NaN or Inf");
  }
}

void Trainer::initialize(const TrainData& train, const PcaConfig& pca_cfg, const CancelFn& cancel) {
  const ModelConfig& c = net_.config();
  validate_data(train, "training data", tc_.constraint != Constraint::None);
  ThreadScope threads(tc_.threads);
  // Feature statistics over the centre row of every window (each audio frame once).
  const int D = c.feature_dim, center = c.window / 2;
  std::vector<double> sum(size_t(D), 0.0), sq(size_t(D), 0.0);
  for (int64_t f = 0; f < train.frames; ++f) {
    const float* row = train.features + (f * c.window + center) * D;
    for (int d = 0; d < D; ++d) {
      sum[size_t(d)] += row[d];
      sq[size_t(d)] += double(row[d]) * row[d];
    }
  }
  norm_.mean.assign(size_t(D), 0.f);
  norm_.std.assign(size_t(D), 1.f);
  for (int d = 0; d < D; ++d) {
    const double mu = sum[size_t(d)] / double(train.frames);
    const double var = std::max(0.0, sq[size_t(d)] / double(train.frames) - mu * mu);
    norm_.mean[size_t(d)] = float(mu);
    norm_.std[size_t(d)] = var > 1e-12 ? float(std::sqrt(var)) : 1.f;  // constant feature: keep scale
  }
  net_.init_params(tc_.seed, params_.data());
  // Output layer: first K principal components of the displacements y - template.
  const int64_t m = 3 * int64_t(c.num_vertices);
  const RowSource rows = [&](int64_t begin, int64_t n, float* out) {
#pragma omp parallel for schedule(dynamic, 16) if (n * m > 65536)
    for (int64_t r = 0; r < n; ++r) {
      const int64_t f = begin + r;
      const float* y = train.vertices + f * m;
      const float* p = train.templates + int64_t(train.template_index[f]) * m;
      float* o = out + r * m;
      for (int64_t j = 0; j < m; ++j) o[j] = y[j] - p[j];
    }
  };
  PcaConfig pc = pca_cfg;
  pc.components = c.num_coeffs;
  pc.seed = tc_.seed;
  if (pc.threads == 0) pc.threads = tc_.threads;
  const PcaResult pca = pca_top_components(train.frames, m, rows, pc, cancel);
  // Mean over frames and vertices of |y - template|^2: the scale of L_r (adam_eps_relative).
  // One partial sum per frame, added in frame order, so the result (and every weight
  // trained with it) does not depend on the thread count or scheduling.
  std::vector<double> frame_sq(size_t(train.frames), 0.0);
#pragma omp parallel for schedule(static) if (train.frames * m > 65536)
  for (int64_t f = 0; f < train.frames; ++f) {
    const float* y = train.vertices + f * m;
    const float* p = train.templates + int64_t(train.template_index[f]) * m;
    double acc = 0;
    for (int64_t j = 0; j < m; ++j) acc += double(y[j] - p[j]) * double(y[j] - p[j]);
    frame_sq[size_t(f)] = acc;
  }
  double sq_sum = 0;
  for (const double v : frame_sq) sq_sum += v;
  const double scale = sq_sum / (double(train.frames) * double(c.num_vertices));
  data_scale_ = scale > 0 && std::isfinite(scale) ? scale : 1.0;
  float* w = params_.data() + net_.layout()[ParamLayout::kOutW].offset;  // (3N, K)
  for (int64_t i = 0; i < m; ++i)
    for (int k = 0; k < c.num_coeffs; ++k) w[i * c.num_coeffs + k] = pca.components(k, i);
  // Start at the data's scale: the output bias is the mean displacement, and row k of the
  // coefficient layer is rescaled so that c_k starts with about the spread of the data's
  // k-th PCA coefficient (sigma_k / sqrt(rows - 1)), taking tanh outputs of rms ~0.5.
  // Without this, Glorot-sized coefficients (std ~0.6 on unit-norm components) put the
  // first predictions tens of millimetres off, which lr 1e-4 takes many epochs to undo.
  float* bout = params_.data() + net_.layout()[ParamLayout::kOutB].offset;
  for (int64_t i = 0; i < m; ++i) bout[i] = pca.mean.size() == m ? pca.mean(i) : 0.f;  // (3N)
  float* w2 = params_.data() + net_.layout()[ParamLayout::kDec2W].offset;  // (K, hidden)
  float* b2 = params_.data() + net_.layout()[ParamLayout::kDec2B].offset;
  const double denom = std::sqrt(double(std::max<int64_t>(train.frames - 1, 1)));
  for (int k = 0; k < c.num_coeffs; ++k) {
    double norm = 0;
    for (int j = 0; j < c.decoder_hidden; ++j) norm += double(w2[k * c.decoder_hidden + j]) * w2[k * c.decoder_hidden + j];
    norm = std::sqrt(norm);
    const double want = pca.singular_values(k) / denom;
    const float scale = norm > 0 ? float(want / (0.5 * norm)) : 0.f;
    for (int j = 0; j < c.decoder_hidden; ++j) w2[k * c.decoder_hidden + j] *= scale;
    b2[k] = 0.f;
  }
  adam_.reset();
  epoch_ = 0;
  step_in_epoch_ = global_step_ = 0;
  std::fill(std::begin(sums_), std::end(sums_), 0.0);
  epoch_seconds_ = 0;
  history_.clear();
  initialized_ = true;
}

float Trainer::effective_adam_eps() const {
  return tc_.adam_eps_relative ? optim::scaled_eps(tc_.adam_eps, data_scale_) : tc_.adam_eps;
}

void Trainer::gather(const TrainData& d, const std::vector<int64_t>& frame, const std::vector<uint8_t>& source,
                     AVec<float>& feat, AVec<float>& style, AVec<float>& res, AVec<float>* rhat) const {
  const ModelConfig& c = net_.config();
  const int B = int(frame.size()), S = c.num_identities, L = c.latent;
  const int64_t m = 3 * int64_t(c.num_vertices), fw = int64_t(c.window) * c.feature_dim;
  feat.resize(size_t(B) * fw);
  style.assign(size_t(B) * S, 0.f);
  res.resize(size_t(B) * m);
  if (rhat) rhat->resize(size_t(B) * L);
#pragma omp parallel for schedule(dynamic, 4) if (int64_t(B) * m > 65536)
  for (int r = 0; r < B; ++r) {
    const int64_t f = frame[size_t(r)];
    const float* windows =
        source[size_t(r)] ? d.features_augmented + int64_t(source[size_t(r)] - 1) * d.frames * fw : d.features;
    std::memcpy(feat.data() + r * fw, windows + f * fw, sizeof(float) * size_t(fw));
    style[size_t(r) * S + size_t(d.identity[f])] = 1.f;
    const float* y = d.vertices + f * m;
    const float* tp = d.templates + int64_t(d.template_index[f]) * m;
    float* o = res.data() + r * m;
    for (int64_t j = 0; j < m; ++j) o[j] = tp[j] - y[j];
    if (rhat) std::memcpy(rhat->data() + size_t(r) * L, d.rhat + f * L, sizeof(float) * L);
  }
}

LossTerms Trainer::step(const TrainData& d, const int64_t* current, int P) {
  require(initialized_, "trainer: call initialize() (or resume) before training");
  const int B = 2 * P;
  Scratch& s = *scratch_;
  const bool need_rhat = tc_.constraint != Constraint::None;
  std::vector<int64_t> frame(static_cast<size_t>(B));
  for (int p = 0; p < P; ++p) {
    const int64_t cur = current[p];
    require(cur >= 0 && cur < d.frames, "trainer: frame index out of range");
    const bool start = cur == 0 || (d.sequence_start && d.sequence_start[cur]);
    frame[size_t(p)] = start ? cur : cur - 1;  // a sequence's first frame pairs with itself
    frame[size_t(P + p)] = cur;
  }
  // Noise augmentation: both frames of a pair come from the same rendering of the audio.
  std::vector<uint8_t> source(static_cast<size_t>(B), 0);
  if (d.features_augmented && tc_.augment_probability > 0) {
    const uint64_t step_key = splitmix64(tc_.seed ^ splitmix64(uint64_t(global_step_) ^ 0xa5a5a5a5ull));
    for (int p = 0; p < P; ++p) {
      const uint64_t h = splitmix64(step_key ^ uint64_t(current[p]));
      const bool aug = double(h >> 11) * 0x1.0p-53 < double(tc_.augment_probability);
      // One copy draws nothing more, so K = 1 keeps the single-copy runs' batches.
      const int copy = d.augmented_copies > 1 ? int(splitmix64(h) % uint64_t(d.augmented_copies)) : 0;
      source[size_t(p)] = source[size_t(P + p)] = aug ? uint8_t(1 + copy) : 0;
    }
  }
  gather(d, frame, source, s.features, s.style, s.residual, need_rhat ? &s.rhat : nullptr);
  Batch<float> batch;
  batch.pairs = P;
  batch.features = s.features.data();
  batch.style = s.style.data();
  batch.residual = s.residual.data();
  batch.rhat = need_rhat ? s.rhat.data() : nullptr;
  LossOptions opt;
  opt.constraint = tc_.constraint;
  opt.lambda1 = tc_.lambda1;
  opt.lambda2 = tc_.lambda2;
  opt.huber_xi = tc_.huber_xi;
  opt.element_weight = element_weight_.empty() ? nullptr : element_weight_.data();
  std::fill(grads_.begin(), grads_.end(), 0.f);
  const LossTerms terms = net_.loss_and_grad(params_.data(), norm_, batch, opt, s.act, grads_.data());
  if (!std::isfinite(terms.total))
    throw std::runtime_error("training diverged: the loss became " + std::to_string(terms.total) +
                             " at step " + std::to_string(global_step_));
  ++global_step_;
  const optim::AdamConfig adam{tc_.learning_rate, tc_.beta1, tc_.beta2, effective_adam_eps()};
  adam_.update(adam, global_step_, params_.data(), grads_.data());
  return terms;
}

EpochStats Trainer::evaluate(const TrainData& d) const {
  require(initialized_, "trainer: not initialised");
  validate_data(d, "validation data", false);
  const ModelConfig& c = net_.config();
  const int64_t m = 3 * int64_t(c.num_vertices);
  const int P = tc_.pairs_per_batch;
  ThreadScope threads(tc_.threads);
  Activations<float> act;
  AVec<float> feat, style, res;
  double pos = 0, vel = 0;
  for (int64_t begin = 0; begin < d.frames; begin += P) {
    const int p = int(std::min<int64_t>(P, d.frames - begin)), B = 2 * p;
    std::vector<int64_t> frame(static_cast<size_t>(B));
    for (int r = 0; r < p; ++r) {
      const int64_t cur = begin + r;
      const bool start = cur == 0 || (d.sequence_start && d.sequence_start[cur]);
      frame[size_t(r)] = start ? cur : cur - 1;
      frame[size_t(p + r)] = cur;
    }
    gather(d, frame, std::vector<uint8_t>(size_t(B), 0), feat, style, res, nullptr);  // clean windows
    act.resize(c, net_.layout(), B);
    net_.forward_coeffs(params_.data(), norm_, B, feat.data(), style.data(), act);
    gemm_abt_add<float>(B, m, c.num_coeffs, act.c.data(),
                        params_.data() + net_.layout()[ParamLayout::kOutW].offset, res.data(),
                        params_.data() + net_.layout()[ParamLayout::kOutB].offset);
    const layers::ReconLoss rl =
        layers::recon_loss_forward_backward(p, m, c.num_vertices, 1.0, 1.0, res.data());
    pos += rl.position * p;
    vel += rl.velocity * p;
  }
  EpochStats s;
  s.val_position = pos / double(d.frames);
  s.val_velocity = vel / double(d.frames);
  s.val_loss = s.val_position + tc_.lambda2 * s.val_velocity;
  return s;
}

bool Trainer::run(const TrainData& train, const TrainData* val, const TrainProgressFn& progress,
                  const CancelFn& cancel) {
  require(initialized_, "trainer: call initialize() (or resume) before run()");
  validate_data(train, "training data", tc_.constraint != Constraint::None);
  if (val) validate_data(*val, "validation data", false);
  ThreadScope threads(tc_.threads);
  const double t0 = now_seconds();
  const int64_t spe = steps_per_epoch(train.frames);
  const int P = int(std::min<int64_t>(tc_.pairs_per_batch, train.frames));
  auto report = [&](bool epoch_end, double val_loss) {
    if (!progress) return;
    TrainProgress pr;
    pr.epoch = epoch_;
    pr.epochs = tc_.epochs;
    pr.step = step_in_epoch_;
    pr.steps_per_epoch = spe;
    pr.global_step = global_step_;
    const double n = double(std::max<int64_t>(1, step_in_epoch_));
    pr.loss = sums_[0] / n;
    pr.position = sums_[1] / n;
    pr.velocity = sums_[2] / n;
    pr.constraint = sums_[3] / n;
    pr.val_loss = val_loss;
    pr.epoch_end = epoch_end;
    pr.seconds = now_seconds() - t0;
    progress(pr);
  };
  while (epoch_ < tc_.epochs) {
    const std::vector<int64_t> order = epoch_order(epoch_, train.frames);
    double te = now_seconds();
    while (step_in_epoch_ < spe) {
      if (cancel && cancel()) {
        epoch_seconds_ += now_seconds() - te;
        if (!tc_.checkpoint_path.empty()) save_checkpoint(tc_.checkpoint_path);
        return false;
      }
      const int64_t first = (step_in_epoch_ * P) % train.frames;
      std::vector<int64_t> cur(static_cast<size_t>(P));
      for (int p = 0; p < P; ++p) cur[size_t(p)] = order[size_t((first + p) % train.frames)];
      const LossTerms t = step(train, cur.data(), P);
      sums_[0] += t.total;
      sums_[1] += t.position;
      sums_[2] += t.velocity;
      sums_[3] += t.constraint;
      ++step_in_epoch_;
      if (step_in_epoch_ % tc_.progress_every == 0 && step_in_epoch_ < spe) report(false, -1);
      if (tc_.checkpoint_every_steps > 0 && global_step_ % tc_.checkpoint_every_steps == 0 &&
          !tc_.checkpoint_path.empty()) {
        epoch_seconds_ += now_seconds() - te;
        te = now_seconds();
        save_checkpoint(tc_.checkpoint_path);
      }
    }
    EpochStats s;
    s.epoch = epoch_;
    s.loss = sums_[0] / double(spe);
    s.position = sums_[1] / double(spe);
    s.velocity = sums_[2] / double(spe);
    s.constraint = sums_[3] / double(spe);
    if (val) {
      const EpochStats v = evaluate(*val);
      s.val_loss = v.val_loss;
      s.val_position = v.val_position;
      s.val_velocity = v.val_velocity;
    }
    s.seconds = epoch_seconds_ + (now_seconds() - te);
    history_.push_back(s);
    report(true, s.val_loss);
    ++epoch_;
    step_in_epoch_ = 0;
    std::fill(std::begin(sums_), std::end(sums_), 0.0);
    epoch_seconds_ = 0;
    if (!tc_.checkpoint_path.empty()) save_checkpoint(tc_.checkpoint_path);
  }
  return true;
}

Model Trainer::model() const {
  require(initialized_, "trainer: not initialised");
  json summary{{"constraint", constraint_name(tc_.constraint)}, {"epochs", epoch_},
               {"global_step", global_step_}, {"seed", tc_.seed},
               {"adam_eps_effective", effective_adam_eps()}};
  if (tc_.lip_weight != 1.0f) {  // recorded only where training left the paper's loss
    summary["lip_weight"] = tc_.lip_weight;
    summary["lip_vertices"] = tc_.lip_vertices.size();
  }
  if (!history_.empty()) {
    // No wall-clock time in the model file: the same data, configs and seed give the
    // same bytes. The epochs' seconds stay in history (the training report).
    json last = stats_to_json(history_.back());
    last.erase("seconds");
    summary["last_epoch"] = std::move(last);
  }
  return Model(net_.config(), names_, norm_, std::vector<float>(params_.begin(), params_.end()),
               {{"training", summary.dump()}});
}

void Trainer::save_checkpoint(const std::string& path) const {
  require(initialized_, "trainer: not initialised");
  st::File f;
  f.metadata["format"] = kCheckpointFormat;
  f.metadata["format_version"] = std::to_string(kCheckpointVersion);
  f.metadata["config"] = model_config_to_json(net_.config());
  f.metadata["train_config"] = train_config_to_json(tc_);
  f.metadata["identities"] = json(names_).dump();
  json hist = json::array();
  for (const auto& h : history_) hist.push_back(stats_to_json(h));
  f.metadata["state"] = json{{"epoch", epoch_}, {"step_in_epoch", step_in_epoch_},
                             {"global_step", global_step_},
                             {"sums", {sums_[0], sums_[1], sums_[2], sums_[3]}},
                             {"epoch_seconds", epoch_seconds_}, {"data_scale", data_scale_},
                             {"history", hist}}
                            .dump();
  detail::put_params(f, net_.layout(), "param.", params_.data());
  detail::put_params(f, net_.layout(), "adam_m.", adam_.first_moment().data());
  detail::put_params(f, net_.layout(), "adam_v.", adam_.second_moment().data());
  detail::put_norm(f, norm_);
  st::write_file(path, f);
}

std::unique_ptr<Trainer> Trainer::resume(const std::string& path, int epochs_override) {
  st::File f = st::read_file(path);
  auto meta = [&](const char* key) -> const std::string& {
    return detail::meta_field(f, key, path, "checkpoint");
  };
  if (meta("format") != kCheckpointFormat)
    throw FormatError(path + ": not a GDPnet checkpoint (format is '" + meta("format") + "')");
  if (meta("format_version") != std::to_string(kCheckpointVersion))
    throw FormatError(path + ": checkpoint format_version '" + meta("format_version") +
                      "' is not supported (expected " + std::to_string(kCheckpointVersion) + ")");
  const ModelConfig mc = model_config_from_json(meta("config"), path + ": metadata 'config'");
  TrainConfig tc = train_config_from_json(meta("train_config"), path + ": metadata 'train_config'");
  // Checkpoints written before adam_eps_relative existed trained with an absolute eps.
  if (!json::parse(meta("train_config")).contains("adam_eps_relative")) tc.adam_eps_relative = false;
  if (epochs_override > 0) tc.epochs = epochs_override;
  std::vector<std::string> names;
  json state;
  try {
    names = json::parse(meta("identities")).get<std::vector<std::string>>();
    state = json::parse(meta("state"));
  } catch (const std::exception& e) {
    throw FormatError(path + ": metadata 'identities' or 'state' is malformed (" + e.what() + ")");
  }
  // The config's sizes are checked against the file's tensors before the trainer
  // allocates its parameter, gradient and moment buffers from them.
  {
    const ParamLayout layout(mc);
    for (const char* prefix : {"param.", "adam_m.", "adam_v."})
      detail::check_params(f, layout, prefix, path);
  }
  std::unique_ptr<Trainer> t;
  try {
    t = std::make_unique<Trainer>(mc, tc, names);
  } catch (const InvalidArgument& e) {
    throw FormatError(path + ": " + e.what());
  }
  const ParamLayout& layout = t->net_.layout();
  detail::take_params(f, layout, "param.", t->params_.data(), path);
  detail::take_params(f, layout, "adam_m.", t->adam_.first_moment().data(), path);
  detail::take_params(f, layout, "adam_v.", t->adam_.second_moment().data(), path);
  t->norm_ = detail::take_norm(f, mc.feature_dim, path);
  try {
    t->epoch_ = state_int<int>(state, "epoch");
    t->step_in_epoch_ = state_int<int64_t>(state, "step_in_epoch");
    t->global_step_ = state_int<int64_t>(state, "global_step");
    const auto sums = state.at("sums").get<std::vector<double>>();
    if (sums.size() != 4) throw FormatError("sums");
    std::copy(sums.begin(), sums.end(), t->sums_);
    t->epoch_seconds_ = state.at("epoch_seconds").get<double>();
    t->data_scale_ = state.value("data_scale", 1.0);  // absent in older checkpoints
    if (!(t->data_scale_ > 0) || !std::isfinite(t->data_scale_)) throw FormatError("data_scale");
    for (const auto& h : state.at("history")) t->history_.push_back(stats_from_json(h));
  } catch (const std::exception& e) {
    throw FormatError(path + ": metadata 'state' is malformed (" + e.what() + ")");
  }
  if (t->epoch_ < 0 || t->step_in_epoch_ < 0 || t->global_step_ < 0)
    throw FormatError(path + ": metadata 'state' has negative counters");
  t->initialized_ = true;
  return t;
}

}  // namespace gdpnet
