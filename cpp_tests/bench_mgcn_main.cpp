// Standalone benchmark of the MGCN geometry autoencoder at VOCASET scale (not a test:
// no timing assertions, and not matched by the test_*.cpp glob).
//
// Mesh: the FLAME sample (5023 vertices) when found, else the demo head (4961).
// Frames: smooth low-rank synthetic displacements (a few millimetres), generated once.
//
// Build: the CMake target gdpnet_bench_mgcn.
// Usage: bench_mgcn [threads=0] [train_steps=30] [batch=32] [encode_frames=4096] [mesh.ply]
//                   [decoder_order=default]
// Prints on stdout one JSON line per metric:
//   {"name":"mgcn_hierarchy_s", ...}       build_hierarchy wall time
//   {"name":"mgcn_train_ms_per_step", ...}  one Adam step of `batch` frames
//   {"name":"mgcn_encode_frames_per_s", ...}
//   {"name":"mgcn_vocaset_train_estimate_s", ...}  the default training schedule
//   {"name":"mgcn_vocaset_encode_estimate_s", ...} 82,000 frames encoded
//   {"name":"mgcn_peak_mib", ...}          peak resident set (VmHWM)
#include "gdpnet/synth/demo_head.h"
#include "gdpnet/io/mesh.h"
#include "gdpnet/mgcn/mgcn.h"

#include <omp.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

namespace {

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double peak_mib() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::atof(line.c_str() + 6) / 1024.0;
  return -1;
}

void metric(const char* name, double value, const char* unit) {
  std::printf("{\"name\":\"%s\",\"value\":%.4g,\"unit\":\"%s\"}\n", name, value, unit);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  using namespace gdpnet;
  const int threads = argc > 1 ? std::atoi(argv[1]) : 0;
  const int steps = argc > 2 ? std::atoi(argv[2]) : 30;
  const int batch = argc > 3 ? std::atoi(argv[3]) : 32;
  const int64_t enc_frames = argc > 4 ? std::atoll(argv[4]) : 4096;
  std::string path = argc > 5 ? argv[5] : "/work/shared/data/flame/FLAME_sample.ply";
  if (threads > 0) omp_set_num_threads(threads);
  mesh::Mesh m;
  if (std::filesystem::exists(path)) {
    m = mesh::read_mesh(path);
  } else {
    m = mesh::make_demo_head().mesh;
    path = "demo head";
  }
  const int N = int(m.V.rows());
  std::fprintf(stderr, "mesh %s: %d vertices, %d threads\n", path.c_str(), N, omp_get_max_threads());

  double t = now();
  mesh::MeshHierarchy h = mesh::build_hierarchy(m.V.cast<double>(), m.F);
  metric("mgcn_hierarchy_s", now() - t, "s");
  std::string sizes;
  for (int s : h.sizes()) sizes += (sizes.empty() ? "" : " ") + std::to_string(s);
  std::fprintf(stderr, "levels: %s\n", sizes.c_str());

  // Frames: d_f = sum_j a_fj field_j over 4 smooth per-vertex fields (a few mm).
  const int64_t total = std::max<int64_t>(enc_frames, int64_t(steps) * batch);
  MatR<float> fields(4, N * 3);
  for (int i = 0; i < N; ++i)
    for (int k = 0; k < 3; ++k) {
      const double x = m.V(i, 0), y = m.V(i, 1), z = m.V(i, 2);
      fields(0, i * 3 + k) = float(2e-3 * std::sin(20 * x + k));
      fields(1, i * 3 + k) = float(2e-3 * std::cos(15 * y + 2 * k));
      fields(2, i * 3 + k) = float(1e-3 * std::sin(25 * z + 10 * x));
      fields(3, i * 3 + k) = float(1e-3 * (k == 1 ? y < -0.03 : 0));
    }
  AVec<float> frames(size_t(total) * N * 3);
  for (int64_t f = 0; f < total; ++f) {
    const Eigen::Vector4f a(std::sin(0.37f * f), std::cos(0.11f * f), std::sin(0.05f * f + 1), std::cos(0.7f * f));
    Eigen::Map<Eigen::RowVectorXf>(frames.data() + f * N * 3, N * 3) = a.transpose() * fields;
  }

  MGCNConfig cfg;
  if (argc > 6) cfg.decoder_order = std::atoi(argv[6]);
  MGCN model(cfg, h, 0);
  MGCNTrainOptions opt;
  opt.epochs = 1;
  opt.batch = batch;
  opt.threads = threads;
  opt.progress_every = 1;
  opt.max_frames = int64_t(steps) * batch;
  // ms per step from the progress times after the first 5 steps (allocation, warm-up).
  double t5 = 0, tend = 0;
  int64_t s5 = 0, send = 0;
  model.train(FrameSource{total, frames.data()}, opt, [&](const MGCNProgress& p) {
    if (p.step == 5) t5 = p.seconds, s5 = p.step;
    tend = p.seconds;
    send = p.step;
  });
  const double step_ms = (tend - t5) * 1000.0 / double(std::max<int64_t>(1, send - s5));
  metric("mgcn_train_ms_per_step", step_ms, "ms");

  const int latent = model.config().latent;
  AVec<float> out(size_t(enc_frames) * latent);
  t = now();
  model.encode(FrameSource{enc_frames, frames.data()}, out.data(), threads);
  const double fps = double(enc_frames) / (now() - t);
  metric("mgcn_encode_frames_per_s", fps, "frames/s");
  // The default schedule (MGCNTrainOptions, docs/mgcn.md): max_frames x epochs frames.
  const MGCNTrainOptions defaults;
  const double train_s = double(defaults.max_frames) * defaults.epochs / batch * step_ms / 1000.0;
  metric("mgcn_vocaset_train_estimate_s", train_s, "s");
  metric("mgcn_vocaset_encode_estimate_s", 82000.0 / fps, "s");
  metric("mgcn_peak_mib", peak_mib(), "MiB");
  return 0;
}
