// Training: loss reduction for every variant, determinism, resume, checkpoints, bad data.
#include "gdpnet/model/trainer.h"

#include "gdpnet/model/safetensors.h"
#include "toy_data.h"

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

using namespace gdpnet;
using gdpnet::testing::make_toy_data;
using gdpnet::testing::toy_config;

namespace {
std::string temp_path(const std::string& name) { return gdpnet::testing::temp_file("gdpnet_trainer_tests", name); }

TrainConfig quick_config(int epochs) {
  TrainConfig tc;
  tc.epochs = epochs;
  tc.pairs_per_batch = 16;
  tc.learning_rate = 1e-3f;
  tc.seed = 7;
  tc.threads = 2;
  return tc;
}

/// A freshly initialised toy trainer (data drawn with `seed`), checkpointed to `path`.
std::unique_ptr<Trainer> checkpointed_toy(uint64_t seed, const std::string& path) {
  const ModelConfig mc = toy_config();
  const auto data = make_toy_data(mc, 2, 60, seed);
  auto t = std::make_unique<Trainer>(mc, quick_config(1), std::vector<std::string>{"x", "y"});
  t->initialize(data.view());
  t->save_checkpoint(path);
  return t;
}
}  // namespace

class VariantTraining : public ::testing::TestWithParam<char> {};

TEST_P(VariantTraining, CutsTheLossByALargeFactor) {
  ModelConfig mc = toy_config();
  TrainConfig tc = quick_config(40);
  apply_variant(GetParam(), mc, tc);
  // The constraint's weight on the toy's scale: the toy's L_r is ~1e-4 and HSIC ~3e-2, so
  // the paper's lambda1 = 0.1 would let the constraint outweigh the reconstruction 30x
  // (docs/evaluation.md); here it is comparable to L_r.
  tc.lambda1 = 1e-3f;
  const auto train = make_toy_data(mc, 8, 120, 1);
  const auto val = make_toy_data(mc, 2, 120, 2);
  Trainer t(mc, tc, {"alice", "bob"});
  t.initialize(train.view());
  const double before = t.evaluate(val.view()).val_loss;
  ASSERT_TRUE(t.run(train.view()));
  const double after = t.evaluate(val.view()).val_loss;
  EXPECT_LT(after, before / 10) << "variant " << GetParam() << ": " << before << " -> " << after;
  ASSERT_EQ(t.history().size(), 40u);
  EXPECT_LT(t.history().back().loss, t.history().front().loss);
}

INSTANTIATE_TEST_SUITE_P(AllVariants, VariantTraining, ::testing::Values('a', 'b', 'c', 'd', 'e', 'f'));

TEST(Trainer, SameSeedAndThreadsGiveIdenticalWeights) {
  ModelConfig mc = toy_config();
  TrainConfig tc = quick_config(2);
  apply_variant('f', mc, tc);
  const auto data = make_toy_data(mc, 4, 100, 3);
  Trainer a(mc, tc, {"x", "y"}), b(mc, tc, {"x", "y"});
  a.initialize(data.view());
  b.initialize(data.view());
  a.run(data.view());
  b.run(data.view());
  ASSERT_EQ(a.params().size(), b.params().size());
  EXPECT_EQ(0, std::memcmp(a.params().data(), b.params().data(), a.params().size() * sizeof(float)));
  TrainConfig other = tc;
  other.seed = 8;
  Trainer c(mc, other, {"x", "y"});
  c.initialize(data.view());
  c.run(data.view());
  EXPECT_NE(0, std::memcmp(a.params().data(), c.params().data(), a.params().size() * sizeof(float)));
}

TEST(Trainer, ResumeEqualsUninterruptedRun) {
  ModelConfig mc = toy_config();
  TrainConfig tc = quick_config(3);
  apply_variant('f', mc, tc);
  const auto data = make_toy_data(mc, 4, 100, 4);
  const auto val = make_toy_data(mc, 1, 100, 5);
  Trainer full(mc, tc, {"x", "y"});
  full.initialize(data.view());
  ASSERT_TRUE(full.run(data.view(), nullptr));

  const std::string ckpt = temp_path("resume.ckpt");
  std::remove(ckpt.c_str());
  TrainConfig tc2 = tc;
  tc2.checkpoint_path = ckpt;
  Trainer part(mc, tc2, {"x", "y"});
  part.initialize(data.view());
  int polls = 0;
  // Cancel in the middle of the second epoch (25 steps per epoch).
  const TrainData val_view = val.view();
  const bool done = part.run(data.view(), &val_view, nullptr, [&] { return ++polls > 37; });
  ASSERT_FALSE(done);
  ASSERT_TRUE(std::filesystem::exists(ckpt));
  auto resumed = Trainer::resume(ckpt);
  EXPECT_EQ(resumed->epoch(), 1);
  EXPECT_EQ(resumed->global_step(), 37);
  ASSERT_TRUE(resumed->run(data.view(), &val_view));
  ASSERT_EQ(resumed->params().size(), full.params().size());
  EXPECT_EQ(0, std::memcmp(resumed->params().data(), full.params().data(),
                           full.params().size() * sizeof(float)));
  EXPECT_EQ(resumed->history().size(), 3u);
}

TEST(Trainer, CorruptCheckpointIsRefused) {
  const std::string path = temp_path("bad.ckpt");
  checkpointed_toy(6, path);
  const auto size = std::filesystem::file_size(path);
  std::filesystem::resize_file(path, size / 2);
  EXPECT_THROW(Trainer::resume(path), FormatError);
  EXPECT_THROW(Trainer::resume(temp_path("does_not_exist.ckpt")), FormatError);
}

TEST(Trainer, CheckpointStateCountersMustBeIntegersInRange) {
  // A float counter (1e30) would be converted to int with undefined behaviour, a huge
  // unsigned one would wrap: both are refused, naming the counter.
  const std::string path = temp_path("state.ckpt");
  checkpointed_toy(9, path);
  const st::File good = st::read_file(path);
  const nlohmann::json state = nlohmann::json::parse(good.metadata.at("state"));
  const nlohmann::json stats = {{"epoch", -1e300}, {"loss", 0}, {"position", 0}, {"velocity", 0}, {"constraint", 0},
                                {"val_loss", 0}, {"val_position", 0}, {"val_velocity", 0}, {"seconds", 0}};
  auto with = [&](const char* key, const nlohmann::json& value) {
    nlohmann::json s = state;
    s[key] = value;
    return s;
  };
  const std::vector<std::pair<std::string, nlohmann::json>> cases = {
      {"'epoch'", with("epoch", 1e30)},
      {"'step_in_epoch'", with("step_in_epoch", 18446744073709551615ull)},
      {"'global_step'", with("global_step", 2.5)},
      {"'epoch'", with("history", nlohmann::json::array({stats}))}};
  for (const auto& [needle, bad_state] : cases) {
    st::File f = good;
    f.metadata["state"] = bad_state.dump();
    st::write_file(path, f);
    try {
      Trainer::resume(path);
      ADD_FAILURE() << "resumed a checkpoint with state " << bad_state.dump();
    } catch (const FormatError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(needle + " must be an integer in range"), std::string::npos) << msg;
    }
  }
}

TEST(Trainer, HugeConfigInCheckpointIsRefusedBeforeAllocating) {
  // The trainer would allocate four buffers of layout.total() floats (3e12 here) from
  // the config; the checkpoint's tensors refuse it first (FormatError, no std::bad_alloc).
  const std::string path = temp_path("huge.ckpt");
  checkpointed_toy(8, path);
  st::File f = st::read_file(path);
  ModelConfig c = toy_config();
  c.num_vertices = 10'000'000;
  c.num_coeffs = 100'000;
  f.metadata["config"] = model_config_to_json(c);
  st::write_file(path, f);
  try {
    Trainer::resume(path);
    ADD_FAILURE() << "resumed a checkpoint whose config disagrees with its tensors";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("the config needs"), std::string::npos) << e.what();
  }
}

TEST(Trainer, BadDataNamesTheProblem) {
  ModelConfig mc = toy_config();
  TrainConfig tc = quick_config(1);
  auto data = make_toy_data(mc, 2, 50, 7);
  Trainer t(mc, tc, {"x", "y"});
  auto expect_msg = [&](const gdpnet::TrainData& d, const std::string& needle) {
    try {
      t.initialize(d);
      ADD_FAILURE() << "no error, expected one mentioning '" << needle << "'";
    } catch (const InvalidArgument& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  auto d = data;
  d.vertices[size_t(3 * mc.num_vertices * 17 + 5)] = std::nanf("");
  expect_msg(d.view(), "vertices of frame 17");
  d = data;
  d.identity[9] = 5;
  expect_msg(d.view(), "identity of frame 9");
  d = data;
  d.template_index[4] = -1;
  expect_msg(d.view(), "template_index of frame 4");
  TrainData no_rhat = data.view();
  no_rhat.rhat = nullptr;
  expect_msg(no_rhat, "r_hat");
}

TEST(Trainer, PcaInitialisedOutputLayerIsOrthonormal) {
  ModelConfig mc = toy_config();
  TrainConfig tc = quick_config(1);
  const auto data = make_toy_data(mc, 3, 80, 8);
  Trainer t(mc, tc, {"x", "y"});
  t.initialize(data.view());
  const Model m = t.model();
  const int64_t M = 3 * mc.num_vertices;
  const CMapR<float> W(m.basis(), M, mc.num_coeffs);
  const MatR<float> gram = W.transpose() * W;
  EXPECT_LT((gram - MatR<float>::Identity(mc.num_coeffs, mc.num_coeffs)).cwiseAbs().maxCoeff(), 1e-4);
  // The bias starts at the mean displacement of the training frames.
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(M);
  const auto v = data.view();
  for (int64_t f = 0; f < v.frames; ++f)
    for (int64_t i = 0; i < M; ++i)
      mean(i) += double(v.vertices[f * M + i]) - v.templates[int64_t(v.template_index[f]) * M + i];
  mean /= double(v.frames);
  for (int64_t i = 0; i < M; ++i) EXPECT_NEAR(m.bias()[i], mean(i), 1e-6) << i;
}

// Noise augmentation: a pair takes its windows from features_augmented with the configured
// probability; p = 0, or augmented windows equal to the clean ones, change nothing.
TEST(Trainer, AugmentedWindowsAreDrawnWithTheConfiguredProbability) {
  ModelConfig mc = toy_config();
  TrainConfig tc = quick_config(2);
  apply_variant('f', mc, tc);
  const auto data = make_toy_data(mc, 4, 100, 11);
  auto run = [&](float p, const float* augmented) {
    TrainConfig c = tc;
    c.augment_probability = p;
    TrainData d = data.view();
    d.features_augmented = augmented;
    Trainer t(mc, c, {"x", "y"});
    t.initialize(d);
    t.run(d);
    return std::vector<float>(t.params().begin(), t.params().end());
  };
  std::vector<float> noisy = data.features;
  for (size_t i = 0; i < noisy.size(); ++i) noisy[i] += 0.5f * std::sin(0.37f * float(i));
  const auto clean = run(0.5f, nullptr);
  EXPECT_EQ(clean, run(0.f, noisy.data())) << "p = 0 must ignore the augmented windows";
  EXPECT_EQ(clean, run(1.f, data.features.data())) << "identical windows must give identical weights";
  const auto half = run(0.5f, noisy.data());
  EXPECT_NE(clean, half);
  EXPECT_EQ(half, run(0.5f, noisy.data())) << "augmentation must be deterministic";
  EXPECT_NE(half, run(1.f, noisy.data()));
}

TEST(Trainer, AugmentedWindowsAreValidated) {
  ModelConfig mc = toy_config();
  TrainConfig tc = quick_config(1);
  const auto data = make_toy_data(mc, 2, 50, 12);
  std::vector<float> noisy = data.features;
  noisy[size_t(mc.window * mc.feature_dim * 23 + 2)] = std::nanf("");
  TrainData d = data.view();
  d.features_augmented = noisy.data();
  Trainer t(mc, tc, {"x", "y"});
  try {
    t.initialize(d);
    ADD_FAILURE() << "NaN in the augmented windows was accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("augmented features of frame 23"), std::string::npos) << e.what();
  }
  tc.augment_probability = 1.5f;
  EXPECT_THROW(tc.validate(), InvalidArgument);
  tc.augment_probability = 0.25f;
  EXPECT_FLOAT_EQ(train_config_from_json(train_config_to_json(tc), "t").augment_probability, 0.25f);
}

// Several degraded copies: an augmented pair picks one copy (the same for both frames); the
// choice only selects windows, so two identical copies train exactly as one, and a second,
// different copy is really used.
TEST(Trainer, AugmentedCopiesAreDrawnUniformly) {
  ModelConfig mc = toy_config();
  TrainConfig tc = quick_config(2);
  apply_variant('f', mc, tc);
  const auto data = make_toy_data(mc, 4, 100, 11);
  const size_t n = data.features.size();
  std::vector<float> a = data.features, b = data.features;
  for (size_t i = 0; i < n; ++i) {
    a[i] += 0.5f * std::sin(0.37f * float(i));
    b[i] -= 0.4f * std::cos(0.23f * float(i));
  }
  auto run = [&](int copies, const std::vector<float>& windows) {
    TrainConfig c = tc;
    c.augment_probability = 0.5f;
    c.augment_copies = copies;
    TrainData d = data.view();
    d.features_augmented = windows.data();
    d.augmented_copies = copies;
    Trainer t(mc, c, {"x", "y"});
    t.initialize(d);
    t.run(d);
    return std::vector<float>(t.params().begin(), t.params().end());
  };
  std::vector<float> aa(a), ab(a);
  aa.insert(aa.end(), a.begin(), a.end());
  ab.insert(ab.end(), b.begin(), b.end());
  const auto one = run(1, a);
  EXPECT_EQ(one, run(2, aa)) << "two identical copies must train as one";
  const auto two = run(2, ab);
  EXPECT_NE(one, two) << "the second copy was never used";
  EXPECT_EQ(two, run(2, ab)) << "the copy draw must be deterministic";

  // The data must hold the copies the config asks for; NaN in a later copy is named.
  TrainConfig c = tc;
  c.augment_copies = 3;
  TrainData d = data.view();
  d.features_augmented = ab.data();
  d.augmented_copies = 2;
  Trainer t(mc, c, {"x", "y"});
  try {
    t.initialize(d);
    ADD_FAILURE() << "2 copies were accepted for a config of 3";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("holds 2 degraded copies, the train config asks for 3"),
              std::string::npos) << e.what();
  }
  c.augment_copies = 2;
  ab[n + size_t(mc.window * mc.feature_dim * 17 + 5)] = std::nanf("");
  Trainer t2(mc, c, {"x", "y"});
  try {
    t2.initialize(d);
    ADD_FAILURE() << "NaN in the second copy was accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("augmented features of frame 17 (copy 1)"), std::string::npos) << e.what();
  }
  c.augment_copies = 0;
  EXPECT_THROW(c.validate(), InvalidArgument);
  c.augment_copies = 4;
  EXPECT_EQ(train_config_from_json(train_config_to_json(c), "t").augment_copies, 4);
}

namespace {
/// The toy's motion shrunk by `factor` around each template (a face that moves less).
gdpnet::testing::ToyData shrunk(gdpnet::testing::ToyData d, float factor) {
  const int64_t m = 3 * int64_t(d.cfg.num_vertices);
  for (int64_t f = 0; f < d.frames; ++f)
    for (int64_t j = 0; j < m; ++j) {
      const float t = d.templates[size_t(d.template_index[size_t(f)] * m + j)];
      float& y = d.vertices[size_t(f * m + j)];
      y = t + factor * (y - t);
    }
  return d;
}
}  // namespace

TEST(Trainer, AdamEpsIsRelativeToTheDataScale) {
  ModelConfig mc = toy_config();
  TrainConfig tc = quick_config(1);
  apply_variant('a', mc, tc);
  const auto data = make_toy_data(mc, 4, 60, 11);
  const int64_t m = 3 * int64_t(mc.num_vertices);
  double sq = 0;
  for (int64_t f = 0; f < data.frames; ++f)
    for (int64_t j = 0; j < m; ++j) {
      const double d = double(data.vertices[size_t(f * m + j)]) -
                       data.templates[size_t(data.template_index[size_t(f)] * m + j)];
      sq += d * d;
    }
  const double want = sq / double(data.frames * mc.num_vertices);
  ASSERT_TRUE(tc.adam_eps_relative);  // the default
  Trainer rel(mc, tc, {"x", "y"});
  rel.initialize(data.view());
  EXPECT_NEAR(rel.data_scale(), want, 1e-9 * want);
  EXPECT_FLOAT_EQ(rel.effective_adam_eps(), float(tc.adam_eps * want));
  tc.adam_eps_relative = false;
  Trainer abs(mc, tc, {"x", "y"});
  abs.initialize(data.view());
  EXPECT_EQ(abs.effective_adam_eps(), tc.adam_eps);
}

TEST(Trainer, RelativeEpsKeepsSmallMotionTraining) {
  // The toy's motion shrunk 100x: the gradients shrink 10^4x (L_r is quadratic), below
  // Adam's absolute eps = 1e-8. With the absolute eps the validation loss then falls to
  // about half in 10 epochs; with the relative one to about a quarter.
  ModelConfig mc = toy_config();
  TrainConfig tc = quick_config(10);
  tc.learning_rate = 1e-3f;
  apply_variant('a', mc, tc);
  auto ratio = [&](float factor, bool relative) {
    const auto train = shrunk(make_toy_data(mc, 8, 120, 1), factor);
    const auto val = shrunk(make_toy_data(mc, 2, 120, 2), factor);
    TrainConfig c = tc;
    c.adam_eps_relative = relative;
    Trainer t(mc, c, {"alice", "bob"});
    t.initialize(train.view());
    const double before = t.evaluate(val.view()).val_loss;
    EXPECT_TRUE(t.run(train.view()));
    return t.evaluate(val.view()).val_loss / before;
  };
  const double relative = ratio(0.01f, true), absolute = ratio(0.01f, false);
  EXPECT_LT(relative, 0.7 * absolute) << "validation loss ratio " << relative << " (relative eps) vs "
                                      << absolute << " (absolute)";
}

TEST(Trainer, CheckpointKeepsTheEpsMode) {
  const std::string ckpt = temp_path("eps.ckpt");
  const auto t = checkpointed_toy(12, ckpt);
  auto back = Trainer::resume(ckpt);
  EXPECT_TRUE(back->train_config().adam_eps_relative);
  EXPECT_EQ(back->data_scale(), t->data_scale());
  EXPECT_EQ(back->effective_adam_eps(), t->effective_adam_eps());
  // A checkpoint from before the field existed (no adam_eps_relative, no data_scale)
  // resumes with the absolute eps it was trained with.
  st::File f = st::read_file(ckpt);
  auto cfg = nlohmann::json::parse(f.metadata.at("train_config"));
  cfg.erase("adam_eps_relative");
  f.metadata["train_config"] = cfg.dump();
  auto state = nlohmann::json::parse(f.metadata.at("state"));
  state.erase("data_scale");
  f.metadata["state"] = state.dump();
  const std::string old = temp_path("eps_old.ckpt");
  st::write_file(old, f);
  auto legacy = Trainer::resume(old);
  EXPECT_FALSE(legacy->train_config().adam_eps_relative);
  EXPECT_EQ(legacy->effective_adam_eps(), TrainConfig{}.adam_eps);
}

namespace {
/// Mean squared training error of vertices [lo, hi) of a trained model on `d` (its first template).
double vertex_error(const Trainer& t, const gdpnet::testing::ToyData& d, int lo, int hi) {
  const Model m = t.model();
  const int n = d.cfg.num_vertices;
  double err = 0;
  int64_t count = 0;
  for (int64_t f = 0; f < d.frames; ++f) {
    if (d.template_index[size_t(f)] != 0) continue;
    std::vector<float> out(size_t(3 * n));
    std::vector<float> one_style(size_t(d.cfg.num_identities), 0.0f);
    one_style[size_t(d.identity[size_t(f)])] = 1.0f;
    m.predict_vertices(1, d.features.data() + f * d.cfg.window * d.cfg.feature_dim, one_style.data(),
                       d.templates.data(), out.data());
    for (int i = 3 * lo; i < 3 * hi; ++i) {
      const double e = double(out[size_t(i)]) - d.vertices[size_t(f * 3 * n + i)];
      err += e * e;
    }
    ++count;
  }
  return err / double(count);
}
}  // namespace

// lip_weight: the weighted vertices' errors count more, so training fits them better than
// the same training without the weight; the weight survives the config's JSON.
TEST(Trainer, LipWeightFitsTheWeightedVerticesBetter) {
  ModelConfig mc = toy_config();
  mc.num_coeffs = 1;  // one output direction for the toy's three motions: not everything fits
  TrainConfig tc = quick_config(25);
  apply_variant('a', mc, tc);
  const auto data = make_toy_data(mc, 4, 100, 11);
  const int lips = std::max(1, mc.num_vertices / 8);
  Trainer plain(mc, tc, {"x", "y"});
  TrainConfig weighted_tc = tc;
  weighted_tc.lip_weight = 30.0f;
  for (int v = 0; v < lips; ++v) weighted_tc.lip_vertices.push_back(v);
  Trainer weighted(mc, weighted_tc, {"x", "y"});
  plain.initialize(data.view());
  weighted.initialize(data.view());
  ASSERT_TRUE(plain.run(data.view()));
  ASSERT_TRUE(weighted.run(data.view()));
  const double e_plain = vertex_error(plain, data, 0, lips), e_weighted = vertex_error(weighted, data, 0, lips);
  EXPECT_LT(e_weighted, 0.85 * e_plain) << "lip error with the weight " << e_weighted << ", without " << e_plain;

  const TrainConfig back = train_config_from_json(train_config_to_json(weighted_tc), "t");
  EXPECT_FLOAT_EQ(back.lip_weight, 30.0f);
  EXPECT_EQ(back.lip_vertices, weighted_tc.lip_vertices);
  TrainConfig bad = weighted_tc;
  bad.lip_vertices = {mc.num_vertices};
  EXPECT_THROW(Trainer(mc, bad, {"x", "y"}), InvalidArgument);
  bad.lip_vertices.clear();
  EXPECT_THROW(bad.validate(), InvalidArgument);
  bad.lip_weight = -1.0f;
  EXPECT_THROW(bad.validate(), InvalidArgument);
  EXPECT_THROW(train_config_from_json(R"({"lip_weight": 2.0, "lip_vertices": [1, -3]})", "t"), FormatError);
  EXPECT_THROW(train_config_from_json(R"({"lip_weight": 2.0, "lip_vertices": "lips"})", "t"), FormatError);
}

// A float field that overflows to inf (1e300 in a JSON config) is refused, not trained with.
TEST(Trainer, ConfigFloatsMustBeFinite) {
  const float inf = std::numeric_limits<float>::infinity();
  for (const char* field : {"lambda1", "lambda2", "huber_xi", "adam_eps"}) {
    TrainConfig tc;
    tc.validate();
    float& f = std::string(field) == "lambda1" ? tc.lambda1
               : std::string(field) == "lambda2" ? tc.lambda2
               : std::string(field) == "huber_xi" ? tc.huber_xi
                                                   : tc.adam_eps;
    f = inf;
    EXPECT_THROW(tc.validate(), InvalidArgument) << field;
    const std::string json = std::string("{\"") + field + "\": 1e300}";
    EXPECT_ANY_THROW(train_config_from_json(json, "t")) << field;
  }
}
