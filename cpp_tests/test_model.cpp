// Model: inference identities, file round trip, refusal of bad files, thread safety.
#include "gdpnet/model/model.h"
#include "gdpnet/model/safetensors.h"
#include "gdpnet/model/trainer.h"

#include "toy_data.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <thread>

using namespace gdpnet;
using gdpnet::testing::make_toy_data;
using gdpnet::testing::toy_config;

namespace {
std::string temp_path(const std::string& name) { return gdpnet::testing::temp_file("gdpnet_model_tests", name); }

// A model trained for 1 epoch and the data it came from.
struct Fixture {
  gdpnet::testing::ToyData data;
  std::unique_ptr<Model> model;
  Fixture() {
    ModelConfig mc = toy_config();
    TrainConfig tc;
    tc.epochs = 1;
    tc.pairs_per_batch = 16;
    tc.learning_rate = 1e-3f;
    apply_variant('f', mc, tc);
    data = make_toy_data(mc, 3, 90, 11);
    Trainer t(mc, tc, {"alice", "bob"});
    t.initialize(data.view());
    t.run(data.view());
    model = std::make_unique<Model>(t.model());
  }
};

const Fixture& fixture() {
  static Fixture f;
  return f;
}

std::vector<float> predict(const Model& m, const std::vector<float>& feats, int64_t frames,
                           const std::vector<float>& style, int threads = 0, int64_t chunk = 512) {
  std::vector<float> out(size_t(frames) * 3 * size_t(m.config().num_vertices));
  PredictOptions opt;
  opt.threads = threads;
  opt.chunk_frames = chunk;
  m.predict_vertices(frames, feats.data(), style.data(), fixture().data.templates.data(), out.data(), opt);
  return out;
}

std::string read_all(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}
void write_all(const std::string& p, const std::string& s) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f << s;
}
}  // namespace

TEST(Model, VerticesAreTemplatePlusBiasPlusBasisTimesCoefficients) {
  const Model& m = *fixture().model;
  const auto& d = fixture().data;
  const int64_t F = 50, M = 3 * m.config().num_vertices;
  const int K = m.config().num_coeffs;
  const auto style = m.style_from_index(1);
  std::vector<float> coeffs(size_t(F * K));
  m.predict_coefficients(F, d.features.data(), style.data(), coeffs.data());
  const auto verts = predict(m, d.features, F, style);
  for (int64_t f = 0; f < F; ++f)
    for (int64_t j = 0; j < M; j += 7) {
      double v = d.templates[size_t(j)] + m.bias()[j];
      for (int k = 0; k < K; ++k) v += double(m.basis()[j * K + k]) * coeffs[size_t(f * K + k)];
      EXPECT_NEAR(verts[size_t(f * M + j)], v, 1e-6);
    }
}

TEST(Model, SaveLoadPredictIsBitIdentical) {
  const Model& m = *fixture().model;
  const std::string path = temp_path("roundtrip.safetensors");
  m.save(path);
  const Model back = Model::load(path);
  EXPECT_EQ(back.identity_names(), m.identity_names());
  EXPECT_EQ(back.config().feature_type, "toy");
  EXPECT_TRUE(back.config().dense && back.config().attention);
  const auto style = m.style_from_name("bob");
  const auto a = predict(m, fixture().data.features, 90, style);
  const auto b = predict(back, fixture().data.features, 90, style);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(float)));
}

TEST(Model, ChunkingAndThreadsDoNotChangeTheResult) {
  const Model& m = *fixture().model;
  const auto style = m.style_from_index(0);
  const auto a = predict(m, fixture().data.features, 200, style, 1, 512);
  const auto b = predict(m, fixture().data.features, 200, style, 2, 7);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) ASSERT_NEAR(a[i], b[i], 1e-6) << i;
}

TEST(Model, ConcurrentPredictCallsAreSafe) {
  const Model& m = *fixture().model;
  const auto style = m.style_from_index(0);
  const auto ref = predict(m, fixture().data.features, 120, style, 1);
  std::vector<std::vector<float>> outs(4);
  std::vector<std::thread> threads;
  for (int i = 0; i < 4; ++i)
    threads.emplace_back([&, i] { outs[size_t(i)] = predict(m, fixture().data.features, 120, style, 1); });
  for (auto& t : threads) t.join();
  for (const auto& o : outs) EXPECT_EQ(0, std::memcmp(o.data(), ref.data(), ref.size() * sizeof(float)));
}

TEST(Model, StylesMixAndRefuseBadInput) {
  const Model& m = *fixture().model;
  const auto mix = m.normalize_style({1.f, 3.f});
  EXPECT_FLOAT_EQ(mix[0], 0.25f);
  // The mean style: equal weights, what normalising equal weights gives.
  EXPECT_EQ(m.mean_style(), (std::vector<float>{0.5f, 0.5f}));
  EXPECT_EQ(m.mean_style(), m.normalize_style({1.f, 1.f}));
  EXPECT_THROW(m.style_from_index(2), InvalidArgument);
  EXPECT_THROW(m.style_from_name("carol"), InvalidArgument);
  EXPECT_THROW(m.normalize_style({0.f, 0.f}), InvalidArgument);
  EXPECT_THROW(m.normalize_style({1.f, -1.f}), InvalidArgument);
  EXPECT_THROW(m.normalize_style({1.f}), InvalidArgument);
  // A mix of the two one-hots lies between their predictions (the network is not linear
  // in the style, so only check it differs from both).
  const auto a = predict(m, fixture().data.features, 10, m.style_from_index(0));
  const auto b = predict(m, fixture().data.features, 10, m.style_from_index(1));
  const auto c = predict(m, fixture().data.features, 10, mix);
  EXPECT_NE(0, std::memcmp(a.data(), c.data(), a.size() * sizeof(float)));
  EXPECT_NE(0, std::memcmp(b.data(), c.data(), b.size() * sizeof(float)));
  auto feats = fixture().data.features;
  feats[100] = std::nanf("");
  EXPECT_THROW(predict(m, feats, 10, m.style_from_index(0)), InvalidArgument);
}

TEST(Model, CancelAndProgress) {
  const Model& m = *fixture().model;
  const auto style = m.style_from_index(0);
  std::vector<float> out(size_t(200) * 3 * m.config().num_vertices);
  PredictOptions opt;
  opt.threads = 1;
  opt.chunk_frames = 20;
  std::vector<int64_t> seen;
  opt.progress = [&](int64_t done, int64_t total) {
    EXPECT_EQ(total, 200);
    seen.push_back(done);
  };
  m.predict_vertices(200, fixture().data.features.data(), style.data(),
                     fixture().data.templates.data(), out.data(), opt);
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back(), 200);
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));
  opt.progress = nullptr;
  opt.cancel = [] { return true; };
  EXPECT_THROW(m.predict_vertices(200, fixture().data.features.data(), style.data(),
                                  fixture().data.templates.data(), out.data(), opt),
               Cancelled);
}

TEST(ModelFile, TruncatedCorruptedAndLyingFilesAreRefused) {
  const Model& m = *fixture().model;
  const std::string good = temp_path("good.safetensors");
  m.save(good);
  const std::string bytes = read_all(good);
  const std::string bad = temp_path("bad.safetensors");
  auto expect_refused = [&](const std::string& content, const std::string& needle) {
    write_all(bad, content);
    try {
      Model::load(bad);
      ADD_FAILURE() << "loaded a bad file; expected an error mentioning '" << needle << "'";
    } catch (const FormatError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << "message names the file";
    }
  };
  for (size_t cut : {size_t(0), size_t(5), size_t(100), bytes.size() / 2, bytes.size() - 1})
    expect_refused(bytes.substr(0, cut), "");
  // Rewrite metadata through the safetensors layer to make consistent-looking liars.
  st::File f = st::read_file(good);
  auto with = [&](const std::function<void(st::File&)>& edit) {
    st::File g = f;
    edit(g);
    return st::serialize(g);
  };
  expect_refused(with([](st::File& g) { g.metadata["format"] = "something-else"; }), "not a GDPnet model");
  expect_refused(with([](st::File& g) { g.metadata["format_version"] = "99"; }), "newer");
  expect_refused(with([](st::File& g) { g.metadata.erase("config"); }), "config");
  expect_refused(with([&m](st::File& g) {
                   auto c = m.config();
                   c.num_vertices = 41;
                   g.metadata["config"] = model_config_to_json(c);
                 }), "dec.out.weight");
  expect_refused(with([](st::File& g) {
                   g.metadata["config"] = R"({"num_vertices": 2000000000})";
                 }), "num_vertices");
  expect_refused(with([](st::File& g) { g.metadata["config"] = "{not json"; }), "JSON");
  expect_refused(with([](st::File& g) { g.metadata["identities"] = R"(["only-one"])"; }), "identity");
  expect_refused(with([](st::File& g) { g.tensors.erase("dec.fc1.bias"); }), "dec.fc1.bias");
  expect_refused(with([](st::File& g) { g.tensors["extra.tensor"] = st::Tensor{{1}, {0.f}}; }), "unexpected");
  expect_refused(with([](st::File& g) { g.tensors["norm.std"].data[0] = 0.f; }), "normalisation");
  expect_refused(with([](st::File& g) { g.tensors["dec.fc2.weight"].data[3] = std::nanf(""); }), "non-finite");
  EXPECT_THROW(Model::load(temp_path("missing.safetensors")), FormatError);
}

TEST(ModelFile, HugeConfigIsRefusedBeforeAllocating) {
  // A config within ModelConfig's limits whose layout needs 3e12 floats (12 TB): the
  // file's tensors refuse it before anything is allocated from it (no std::bad_alloc).
  const std::string good = temp_path("good_huge.safetensors");
  fixture().model->save(good);
  st::File f = st::read_file(good);
  ModelConfig c = fixture().model->config();
  c.num_vertices = 10'000'000;
  c.num_coeffs = 100'000;
  f.metadata["config"] = model_config_to_json(c);
  const std::string bad = temp_path("huge_config.safetensors");
  st::write_file(bad, f);
  try {
    Model::load(bad);
    ADD_FAILURE() << "loaded a model whose config disagrees with its tensors";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("the config needs"), std::string::npos) << e.what();
  }
}
