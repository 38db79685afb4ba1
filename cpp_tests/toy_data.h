// A small, learnable speech-to-motion problem for tests: a smooth hidden "articulation"
// signal a_t drives both the feature windows (through a fixed random map) and the mesh
// displacements (through a fixed random basis scaled per subject), so a network can
// learn the mapping and its loss must drop far below its initial value.
#pragma once

#include "gdpnet/model/trainer.h"

#include <cmath>
#include <filesystem>
#include <string>
#include <random>
#include <vector>

namespace gdpnet::testing {

/// A path `name` inside the folder `suite` of the system's temporary directory.
inline std::string temp_file(const std::string& suite, const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / suite;
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}

struct ToyData {
  ModelConfig cfg;
  std::vector<float> features, vertices, templates, rhat;
  std::vector<int32_t> template_index, identity;
  std::vector<uint8_t> sequence_start;
  int64_t frames = 0;
  TrainData view() const {
    TrainData d;
    d.frames = frames;
    d.features = features.data();
    d.vertices = vertices.data();
    d.num_templates = int(templates.size() / (3 * size_t(cfg.num_vertices)));
    d.templates = templates.data();
    d.template_index = template_index.data();
    d.identity = identity.data();
    d.sequence_start = sequence_start.data();
    d.rhat = rhat.data();
    return d;
  }
};

inline ModelConfig toy_config() {
  ModelConfig c;
  c.num_vertices = 40;
  c.feature_dim = 6;
  c.num_identities = 2;
  c.num_coeffs = 8;
  c.latent = 16;
  c.decoder_hidden = 32;
  c.filters = {8, 8, 16, 16};
  c.feature_type = "toy";
  return c;
}

/// `sequences` sequences of `length` frames, alternating between the two subjects.
/// `seed` draws the articulation signals; the feature map, the motion basis and the
/// templates come from `world_seed`, shared by training and validation sets.
inline ToyData make_toy_data(const ModelConfig& cfg, int sequences, int length, uint64_t seed,
                             uint64_t world_seed = 1234) {
  ToyData t;
  t.cfg = cfg;
  const int N = cfg.num_vertices, D = cfg.feature_dim, A = 3, W = cfg.window;
  const int64_t M = 3 * int64_t(N);
  std::mt19937_64 rng(world_seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> feat_map(size_t(D) * A), basis(size_t(M) * A), rmap(size_t(cfg.latent) * M);
  for (auto& v : feat_map) v = g(rng);
  for (auto& v : basis) v = 0.01 * g(rng);
  for (auto& v : rmap) v = g(rng) / std::sqrt(double(M)) * 200.0;
  const int subjects = std::min(2, cfg.num_identities);
  for (int s = 0; s < subjects; ++s)
    for (int64_t j = 0; j < M; ++j) t.templates.push_back(float(0.1 * g(rng)));
  rng.seed(seed);
  t.frames = int64_t(sequences) * length;
  for (int q = 0; q < sequences; ++q) {
    const int subj = q % subjects;
    const double gain = subj == 0 ? 1.0 : 1.5;  // the subject's speaking style
    // Smooth articulation: sum of two sinusoids with random frequencies per channel.
    std::vector<double> a(size_t(length + W) * A);
    for (int k = 0; k < A; ++k) {
      const double f1 = 0.05 + 0.1 * std::abs(g(rng)), f2 = 0.1 + 0.1 * std::abs(g(rng)), ph = g(rng);
      for (int i = 0; i < length + W; ++i)
        a[size_t(i * A + k)] = std::sin(f1 * i + ph) + 0.5 * std::sin(f2 * i);
    }
    for (int i = 0; i < length; ++i) {
      // window: rows i-8 .. i+7 of the feature signal (zeros outside the sequence)
      for (int w = 0; w < W; ++w) {
        const int src = i - W / 2 + w;
        for (int d = 0; d < D; ++d) {
          double v = 0;
          if (src >= 0 && src < length)
            for (int k = 0; k < A; ++k) v += feat_map[size_t(d * A + k)] * a[size_t((src + W / 2) * A + k)];
          t.features.push_back(float(v + 0.01 * g(rng)));
        }
      }
      std::vector<double> disp(size_t(M), 0.0);
      for (int64_t j = 0; j < M; ++j) {
        for (int k = 0; k < A; ++k)
          disp[size_t(j)] += gain * basis[size_t(j * A + k)] * std::tanh(a[size_t((i + W / 2) * A + k)]);
        t.vertices.push_back(t.templates[size_t(subj * M + j)] + float(disp[size_t(j)]));
      }
      for (int l = 0; l < cfg.latent; ++l) {  // a non-linear "geometry code" of the frame
        double v = 0;
        for (int64_t j = 0; j < M; ++j) v += rmap[size_t(l * M + j)] * disp[size_t(j)];
        t.rhat.push_back(float(std::tanh(v)));
      }
      t.template_index.push_back(subj);
      t.identity.push_back(subj);
      t.sequence_start.push_back(i == 0 ? 1 : 0);
    }
  }
  return t;
}

}  // namespace gdpnet::testing
