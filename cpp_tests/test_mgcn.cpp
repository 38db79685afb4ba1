// MGCN geometry autoencoder: mesh hierarchy invariants (on meshes built in code, the
// demo head and the FLAME sample), gradient checks of the Chebyshev convolution, the
// graph pooling and the whole model, training, encoding and the strict model file.
#include "gdpnet/synth/demo_head.h"
#include "gdpnet/layers/cheb_conv.h"
#include "gdpnet/layers/graph_pool.h"
#include "gdpnet/io/mesh.h"
#include "gdpnet/mgcn/mesh_hierarchy.h"
#include "gdpnet/mgcn/mgcn.h"

#include "gradcheck.h"

#include <cstdio>
#include <filesystem>
#include <fstream>

using namespace gdpnet;
using namespace gdpnet::layers;
using gdpnet::testing::expect_gradient;
using gdpnet::testing::numeric_check;
using gdpnet::testing::random_vector;
using Vec = std::vector<double>;

using gdpnet::testing::dot;

namespace {

/// A bumpy height field on an nx by ny grid, two triangles per cell.
mesh::Mesh grid_mesh(int nx, int ny) {
  mesh::Mesh m;
  m.V.resize(nx * ny, 3);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const float x = float(i) / float(nx - 1), y = float(j) / float(ny - 1);
      m.V.row(j * nx + i) << x, y, 0.2f * std::sin(3.f * x) * std::cos(2.f * y) + 0.05f * x * y;
    }
  m.F.resize(2 * (nx - 1) * (ny - 1), 3);
  int f = 0;
  for (int j = 0; j + 1 < ny; ++j)
    for (int i = 0; i + 1 < nx; ++i) {
      const int a = j * nx + i, b = a + 1, c = a + nx, d = c + 1;
      m.F.row(f++) << a, b, d;
      m.F.row(f++) << a, d, c;
    }
  return m;
}

mesh::MeshHierarchy hierarchy_of(const mesh::Mesh& m, std::vector<double> factors) {
  mesh::HierarchyConfig hc;
  hc.factors = std::move(factors);
  return mesh::build_hierarchy(m.V.cast<double>(), m.F, hc);
}

std::string shared_flame() {
  return std::string(
#ifdef GDPNET_SHARED_DIR
             GDPNET_SHARED_DIR
#else
             "/work/shared"
#endif
             ) +
         "/data/flame/FLAME_sample.ply";
}

/// The invariants every hierarchy must satisfy; returns the level sizes as text.
std::string check_hierarchy(const mesh::MeshHierarchy& h, const std::string& what) {
  std::string sizes;
  for (int l = 0; l < h.num_levels(); ++l) {
    sizes += (l ? " -> " : "") + std::to_string(h.size(l));
    const mesh::SparseR& Lt = h.levels[size_t(l)].laplacian;
    EXPECT_EQ(Lt.rows(), h.size(l));
    // L~ is symmetric with a zero diagonal, and L = L~ + I annihilates sqrt(degree).
    const mesh::SparseR asym = Lt - mesh::SparseR(Lt.transpose());
    EXPECT_LT(asym.norm(), 1e-15) << what << " level " << l;
    EXPECT_LT(Lt.diagonal().cwiseAbs().maxCoeff(), 1e-15) << what << " level " << l;
    Eigen::VectorXd sq(h.size(l));
    for (int i = 0; i < h.size(l); ++i) sq[i] = std::sqrt(double(Lt.row(i).nonZeros()));
    EXPECT_LT(((Lt * sq) + sq).cwiseAbs().maxCoeff(), 1e-12) << what << " level " << l;
  }
  for (int l = 0; l + 1 < h.num_levels(); ++l) {
    const mesh::SparseR &D = h.down[size_t(l)], &U = h.up[size_t(l)];
    EXPECT_EQ(D.rows(), h.size(l + 1));
    EXPECT_EQ(D.cols(), h.size(l));
    for (int i = 0; i < D.rows(); ++i) {  // D selects the surviving vertices
      EXPECT_EQ(D.row(i).nonZeros(), 1) << what;
      mesh::SparseR::InnerIterator it(D, i);
      EXPECT_EQ(it.col(), h.kept[size_t(l)][size_t(i)]);
      EXPECT_EQ(it.value(), 1.0);
      EXPECT_EQ(h.levels[size_t(l) + 1].V.row(i), h.levels[size_t(l)].V.row(it.col()));
    }
    EXPECT_EQ(U.rows(), h.size(l));
    EXPECT_EQ(U.cols(), h.size(l + 1));
    for (int i = 0; i < U.rows(); ++i) {  // barycentric rows
      double s = 0;
      for (mesh::SparseR::InnerIterator it(U, i); it; ++it) {
        EXPECT_GE(it.value(), -1e-12);
        EXPECT_LE(it.value(), 1 + 1e-12);
        s += it.value();
      }
      EXPECT_NEAR(s, 1.0, 1e-12) << what << " level " << l << " row " << i;
    }
    // Surviving vertices up-sample to themselves.
    for (int i = 0; i < D.rows(); ++i) {
      const int k = h.kept[size_t(l)][size_t(i)];
      EXPECT_NEAR(U.coeff(k, i), 1.0, 1e-9) << what << " level " << l << " kept vertex " << k;
    }
  }
  return sizes;
}

/// Relative RMS error of U D f against f for a smooth f of the positions, through
/// `depth` levels down and back up.
double smooth_field_error(const mesh::MeshHierarchy& h, int depth, double freq) {
  const MatR<double>& V = h.levels[0].V;
  const double extent = (V.colwise().maxCoeff() - V.colwise().minCoeff()).maxCoeff();
  const double k = freq / extent;
  Eigen::VectorXd f(V.rows());
  for (Eigen::Index i = 0; i < V.rows(); ++i)
    f[i] = std::sin(k * V(i, 0)) + std::cos(0.8 * k * V(i, 1)) + 0.5 * std::sin(1.3 * k * V(i, 2));
  Eigen::VectorXd g = f;
  for (int l = 0; l < depth; ++l) g = h.down[size_t(l)] * g;
  for (int l = depth - 1; l >= 0; --l) g = h.up[size_t(l)] * g;
  const double mean = f.mean();
  return std::sqrt((g - f).squaredNorm() / (f.array() - mean).square().sum());
}

}  // namespace

TEST(MeshHierarchy, GridInvariantsAndDeterminism) {
  const mesh::Mesh m = grid_mesh(20, 16);
  const mesh::MeshHierarchy h = hierarchy_of(m, {4, 4});
  const std::string sizes = check_hierarchy(h, "grid");
  EXPECT_EQ(h.size(1), 80);
  EXPECT_EQ(h.size(2), 20);
  const mesh::MeshHierarchy again = hierarchy_of(m, {4, 4});
  for (int l = 0; l < 2; ++l) {
    EXPECT_EQ(again.kept[size_t(l)], h.kept[size_t(l)]);
    EXPECT_EQ(Eigen::MatrixXd(again.up[size_t(l)]), Eigen::MatrixXd(h.up[size_t(l)]));
  }
  // Quadric decimation is scale invariant: powers of two scale every error exactly.
  for (double s : {1024.0, 1.0 / 1024.0}) {
    mesh::Mesh scaled = m;
    scaled.V *= float(s);
    const mesh::MeshHierarchy hs = hierarchy_of(scaled, {4, 4});
    for (int l = 0; l < 2; ++l) EXPECT_EQ(hs.kept[size_t(l)], h.kept[size_t(l)]) << "scale " << s;
  }
  // A coarse grid (80 vertices left on the unit square): interpolation error of ~7%.
  EXPECT_LT(smooth_field_error(h, 1, 2.0), 0.1);
}

TEST(MeshHierarchy, DemoHead) {
  const mesh::DemoHead head = mesh::make_demo_head();
  const mesh::MeshHierarchy h = hierarchy_of(head.mesh, {4, 4, 4, 4});
  const std::string sizes = check_hierarchy(h, "demo head");
  std::printf("[ sizes    ] demo head: %s\n", sizes.c_str());
  ::testing::Test::RecordProperty("demo_head_levels", sizes);
  ASSERT_EQ(h.num_levels(), 5);
  for (int l = 1; l < 5; ++l) EXPECT_NEAR(double(h.size(l)), std::ceil(h.size(l - 1) / 4.0), 2.0) << sizes;
  const double e1 = smooth_field_error(h, 1, 3.0), e2 = smooth_field_error(h, 2, 3.0);
  std::printf("[ smooth   ] demo head: U D f error %.4f (1 level), %.4f (2 levels)\n", e1, e2);
  EXPECT_LT(e1, 0.02);
  EXPECT_LT(e2, 0.06);
}

TEST(MeshHierarchy, FlameSample) {
  const std::string path = shared_flame();
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "FLAME sample not found at " << path << ": skipping";
  const mesh::Mesh m = mesh::read_mesh(path);
  const mesh::MeshHierarchy h = hierarchy_of(m, {4, 4, 4, 4});
  const std::string sizes = check_hierarchy(h, "FLAME");
  std::printf("[ sizes    ] FLAME: %s\n", sizes.c_str());
  ::testing::Test::RecordProperty("flame_levels", sizes);
  EXPECT_EQ(h.sizes(), (std::vector<int>{5023, 1256, 314, 79, 20}));
  const double e1 = smooth_field_error(h, 1, 3.0), e2 = smooth_field_error(h, 2, 3.0);
  std::printf("[ smooth   ] FLAME: U D f error %.4f (1 level), %.4f (2 levels)\n", e1, e2);
  EXPECT_LT(e1, 0.02);
  EXPECT_LT(e2, 0.06);
}

TEST(MeshHierarchy, RefusesBadInput) {
  mesh::Mesh m = grid_mesh(5, 5);
  m.F(0, 0) = 99;
  EXPECT_THROW(hierarchy_of(m, {2}), InvalidArgument);
  EXPECT_THROW(hierarchy_of(grid_mesh(5, 5), {1.0}), InvalidArgument);
}

TEST(MeshHierarchy, ClosestBarycentric) {
  const Eigen::Vector3d a(0, 0, 0), b(1, 0, 0), c(0, 1, 0);
  EXPECT_TRUE(mesh::closest_barycentric({0.25, 0.25, 1}, a, b, c).isApprox(Eigen::Vector3d(0.5, 0.25, 0.25)));
  EXPECT_TRUE(mesh::closest_barycentric({-1, -1, 0}, a, b, c).isApprox(Eigen::Vector3d(1, 0, 0)));
  EXPECT_TRUE(mesh::closest_barycentric({1, 1, 0}, a, b, c).isApprox(Eigen::Vector3d(0, 0.5, 0.5)));
  EXPECT_TRUE(mesh::closest_barycentric({0.5, -2, 3}, a, b, c).isApprox(Eigen::Vector3d(0.5, 0.5, 0)));
}

// L = <y, R> with a fixed random R has dL/dy = R.
TEST(GradCheck, ChebConvInputWeightsBias) {
  const mesh::MeshHierarchy h = hierarchy_of(grid_mesh(5, 4), {2});
  const Csr<double> L(h.levels[0].laplacian);
  for (int K : {1, 2, 3, 5}) {
    const ChebConvShape s{L.rows, 2, 3, 4, K};
    Vec x = random_vector(size_t(s.in_size()), 1), w = random_vector(size_t(s.weight_size()), 2),
        b = random_vector(4, 3);
    const Vec R = random_vector(size_t(s.out_size()), 4);
    auto loss = [&](const Vec& xx, const Vec& ww, const Vec& bb) {
      Vec col(size_t(s.col_size())), y(size_t(s.out_size()));
      cheb_conv_forward(s, L, xx.data(), ww.data(), bb.data(), col.data(), y.data());
      return dot(y, R);
    };
    Vec col(size_t(s.col_size())), y(size_t(s.out_size())), dcol(size_t(s.col_size()));
    Vec dx(x.size(), 0.0), dw(w.size(), 0.0), db(4, 0.0);
    cheb_conv_forward(s, L, x.data(), w.data(), b.data(), col.data(), y.data());
    cheb_conv_backward(s, L, R.data(), col.data(), w.data(), dcol.data(), dx.data(), dw.data(), db.data());
    const std::string tag = "cheb_conv K=" + std::to_string(K);
    expect_gradient(tag + " dx", numeric_check([&](const Vec& v) { return loss(v, w, b); }, x, dx));
    expect_gradient(tag + " dw", numeric_check([&](const Vec& v) { return loss(x, v, b); }, w, dw));
    expect_gradient(tag + " db", numeric_check([&](const Vec& v) { return loss(x, w, v); }, b, db));
  }
}

TEST(ChebConv, MatchesDensePolynomial) {
  const mesh::MeshHierarchy h = hierarchy_of(grid_mesh(6, 5), {2});
  const Csr<double> L(h.levels[0].laplacian);
  const Eigen::MatrixXd Ld = Eigen::MatrixXd(h.levels[0].laplacian);
  const int N = L.rows, K = 4;
  const ChebConvShape s{N, 1, 1, 1, K};
  const Vec x = random_vector(size_t(N), 5), w = random_vector(size_t(K), 6);
  Vec col(static_cast<size_t>(s.col_size())), y(static_cast<size_t>(N));
  cheb_conv_forward(s, L, x.data(), w.data(), static_cast<const double*>(nullptr), col.data(), y.data());
  // T_0..T_3 of L~ written out: 1, L, 2L^2 - 1, 4L^3 - 3L.
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(N, N);
  const Eigen::MatrixXd P = w[0] * I + w[1] * Ld + w[2] * (2 * Ld * Ld - I) + w[3] * (4 * Ld * Ld * Ld - 3 * Ld);
  const Eigen::VectorXd ref = P * Eigen::Map<const Eigen::VectorXd>(x.data(), N);
  for (int i = 0; i < N; ++i) EXPECT_NEAR(y[size_t(i)], ref[i], 1e-12);
}

TEST(GradCheck, GraphPoolDownAndUp) {
  const mesh::MeshHierarchy h = hierarchy_of(grid_mesh(6, 5), {3});
  for (int up = 0; up < 2; ++up) {
    const Csr<double> S(up ? h.up[0] : h.down[0]);
    const Csr<double> St = S.transpose();
    const int B = 3, C = 2;
    Vec x = random_vector(size_t(S.cols) * B * C, 1);
    const Vec R = random_vector(size_t(S.rows) * B * C, 2);
    auto loss = [&](const Vec& xx) {
      Vec y(R.size());
      graph_pool_forward(S, B, C, xx.data(), y.data());
      return dot(y, R);
    };
    Vec dx(x.size(), 0.0);
    graph_pool_backward(St, B, C, R.data(), dx.data());
    expect_gradient(up ? "up-sampling" : "down-sampling", numeric_check(loss, x, dx));
  }
}

TEST(GradCheck, WholeMGCN) {
  const mesh::MeshHierarchy h = hierarchy_of(grid_mesh(8, 7), {2, 2});
  for (bool softmax : {true, false}) {
    const bool tanh_latent = softmax;  // both variants of each option
    MGCNConfig c;
    c.orders = {1, 2, 3};
    c.filters = {3, 4};
    c.latent = 5;
    c.decoder_order = 3;
    c.softmax_fusion = softmax;
    c.tanh_latent = tanh_latent;
    MGCNNet<double> net(c, h);
    const int B = 2, N = net.vertices();
    Vec p(size_t(net.layout().total()));
    net.init_params(7, p.data());
    for (auto& v : p) v += 0.05 * std::sin(double(&v - p.data()));  // non-zero biases and alpha
    const Vec x = random_vector(size_t(N) * B * 3, 9);
    MGCNActs<double> act;
    net.resize(act, B);
    Vec g(p.size(), 0.0);
    const double scale = 1.0 / (B * N * 3);
    const double l0 = net.loss_and_grad(p.data(), B, x.data(), scale, act, g.data()) * scale;
    EXPECT_GT(l0, 0);
    auto loss = [&](const Vec& pp) {
      MGCNActs<double> a;
      net.resize(a, B);
      Vec gg(pp.size(), 0.0);
      return net.loss_and_grad(pp.data(), B, x.data(), scale, a, gg.data()) * scale;
    };
    expect_gradient(std::string("whole MGCN, ") + (softmax ? "softmax fusion, tanh" : "plain fusion, linear") + " latent",
                    numeric_check(loss, p, g, 1e-6), 1e-5);
  }
}

namespace {

/// Low-rank smooth displacement frames on a mesh: d_f = sum_j a_fj * field_j.
AVec<float> synthetic_frames(const MatR<float>& V, int frames, uint64_t seed) {
  const int N = int(V.rows());
  const Vec coef = random_vector(size_t(frames) * 3, seed);
  AVec<float> d(size_t(frames) * N * 3);
  for (int f = 0; f < frames; ++f)
    for (int i = 0; i < N; ++i) {
      const double x = V(i, 0) * 10, y = V(i, 1) * 10, z = V(i, 2) * 10;
      const double a = coef[size_t(f) * 3], b = coef[size_t(f) * 3 + 1], c = coef[size_t(f) * 3 + 2];
      float* o = &d[(size_t(f) * N + i) * 3];
      o[0] = float(1e-3 * (a * std::sin(x) + c * y));
      o[1] = float(1e-3 * (b * std::cos(y) * (x > 0 ? 1 : -1) + a * z));
      o[2] = float(1e-3 * (c * std::sin(z + y) + b));
    }
  return d;
}

struct SmallSetup {
  mesh::DemoHead head;
  MGCNConfig cfg;
  mesh::MeshHierarchy h;
  SmallSetup() {
    mesh::DemoHeadConfig hc;
    hc.columns = 40;
    hc.rows = 30;
    head = mesh::make_demo_head(hc);
    h = hierarchy_of(head.mesh, {4, 4, 4});
    cfg.orders = {2, 3};
    cfg.filters = {8, 8, 8};
    cfg.latent = 8;
    cfg.decoder_order = 3;
  }
};

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("gdpnet_test_" + name)).string();
}

}  // namespace

TEST(MGCN, TrainsEncodesDecodesAndRoundTrips) {
  SmallSetup s;
  const int F = 96, N = int(s.head.mesh.V.rows());
  const AVec<float> d = synthetic_frames(s.head.mesh.V, F, 3);
  MGCN m(s.cfg, s.h, 1);
  FrameSource src{F, d.data()};
  MGCNTrainOptions opt;
  opt.epochs = 25;
  opt.batch = 16;
  opt.learning_rate = 3e-3;
  opt.lr_decay = 1.0;
  int calls = 0;
  const std::vector<double> hist = m.train(src, opt, [&](const MGCNProgress&) { ++calls; });
  ASSERT_EQ(hist.size(), 25u);
  EXPECT_GT(calls, 0);
  EXPECT_LT(hist.back(), 0.3 * hist.front()) << "loss " << hist.front() << " -> " << hist.back();
  // Encoding does not depend on the thread count or the chunk, decoding restores units.
  AVec<float> r1(size_t(F) * 8), r2(size_t(F) * 8), r3(size_t(F) * 8);
  m.encode(src, r1.data(), 1, 32);
  m.encode(src, r2.data(), 2, 32);
  EXPECT_EQ(r1, r2);
  m.encode(src, r3.data(), 2, 7);
  for (size_t i = 0; i < r1.size(); ++i) EXPECT_NEAR(r1[i], r3[i], 1e-5f * (1 + std::abs(r1[i])));
  AVec<float> rec(size_t(F) * N * 3);
  m.decode(F, r1.data(), rec.data());
  double err = 0, ref = 0;
  for (size_t i = 0; i < rec.size(); ++i) {
    err += (rec[i] - d[i]) * (rec[i] - d[i]);
    ref += d[i] * d[i];
  }
  EXPECT_LT(std::sqrt(err / ref), 0.6);
  // Templates: vertices minus the template give the same latents.
  AVec<float> verts(d.size());
  for (size_t i = 0; i < d.size(); ++i) verts[i] = d[i] + s.head.mesh.V.data()[i % size_t(N * 3)];
  FrameSource with_t{F, verts.data(), s.head.mesh.V.data(), 1, nullptr};
  AVec<float> r4(r1.size());
  m.encode(with_t, r4.data(), 2, 32);
  for (size_t i = 0; i < r1.size(); ++i) EXPECT_NEAR(r1[i], r4[i], 1e-3f * (1 + std::abs(r1[i])));
  // Save and load: same latents, bit for bit.
  const std::string path = temp_path("mgcn.safetensors");
  m.save(path);
  const MGCN back = MGCN::load(path);
  EXPECT_EQ(back.hierarchy().sizes(), m.hierarchy().sizes());
  AVec<float> r5(r1.size());
  back.encode(src, r5.data(), 2, 32);
  EXPECT_EQ(r1, r5);
  std::filesystem::remove(path);
}

TEST(MGCN, TrainingIsDeterministic) {
  SmallSetup s;
  const int F = 40;
  const AVec<float> d = synthetic_frames(s.head.mesh.V, F, 4);
  FrameSource src{F, d.data()};
  MGCNTrainOptions opt;
  opt.epochs = 2;
  opt.batch = 8;
  opt.threads = 2;
  opt.max_frames = 30;
  MGCN a(s.cfg, s.h, 5), b(s.cfg, s.h, 5);
  EXPECT_EQ(a.train(src, opt), b.train(src, opt));
  EXPECT_EQ(a.params(), b.params());
}

TEST(MGCN, RefusesBadInputAndCancels) {
  SmallSetup s;
  MGCN m(s.cfg, s.h, 1);
  const int F = 8;
  AVec<float> d = synthetic_frames(s.head.mesh.V, F, 4);
  MGCNTrainOptions opt;
  opt.epochs = 3;
  EXPECT_THROW(m.train(FrameSource{F, d.data()}, opt, nullptr, [] { return true; }), Cancelled);
  d[5] = std::nanf("");
  AVec<float> r(size_t(F) * 8);
  EXPECT_THROW(m.encode(FrameSource{F, d.data()}, r.data()), InvalidArgument);
  std::vector<int32_t> idx(F, 3);
  EXPECT_THROW(m.encode(FrameSource{F, d.data(), s.head.mesh.V.data(), 1, idx.data()}, r.data()), InvalidArgument);
  MGCNConfig bad = s.cfg;
  bad.filters = {8, 8, 8, 8, 8};  // needs 6 levels, the hierarchy has 4
  EXPECT_THROW(MGCN(bad, s.h, 0), InvalidArgument);
}

TEST(MGCN, ConfigJsonRefusesIntegersOutsideTheIntRange) {
  // 2^32 + 2 would otherwise wrap to 2 and pass validation as a different config.
  EXPECT_EQ(MGCNConfig::from_json(R"({"latent": 2, "orders": [1], "filters": [8]})", "c").latent, 2);
  for (const char* text : {R"({"latent": 4294967298})", R"({"orders": [4294967297]})",
                           R"({"filters": [-4294967288]})", R"({"decoder_order": 18446744073709551615})"}) {
    try {
      MGCNConfig::from_json(text, "cfg");
      ADD_FAILURE() << "accepted " << text;
    } catch (const FormatError& e) {
      EXPECT_NE(std::string(e.what()).find("int range"), std::string::npos) << e.what();
    }
  }
}

TEST(MGCN, LoaderRefusesTruncatedAndLyingFiles) {
  SmallSetup s;
  MGCN m(s.cfg, s.h, 1);
  const std::string path = temp_path("mgcn_bad.safetensors");
  m.save(path);
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  auto expect_refused = [&](const std::string& image, const std::string& needle) {
    {
      std::ofstream out(path, std::ios::binary | std::ios::trunc);
      out << image;
    }
    try {
      MGCN::load(path);
      ADD_FAILURE() << "loaded a bad file (" << needle << ")";
    } catch (const FormatError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(path), std::string::npos) << msg;
      EXPECT_NE(msg.find(needle), std::string::npos) << msg;
    }
  };
  expect_refused(bytes.substr(0, bytes.size() - 100), path);  // truncated
  std::string lying = bytes;
  const std::string key = R"(\"latent\":8)";  // the config JSON sits escaped in the header
  const size_t at = lying.find(key);
  ASSERT_NE(at, std::string::npos);
  lying.replace(at, key.size(), R"(\"latent\":9)");
  expect_refused(lying, "enc.fc.weight");  // config says 9, tensors hold 8
  std::string other = bytes;
  const size_t fmt = other.find("gdpnet-mgcn");
  other.replace(fmt, 11, "gdpnet-xxxx");
  expect_refused(other, "format");
  std::filesystem::remove(path);
}

TEST(ChebConv, ContiguousBasisPathMatches) {
  const mesh::MeshHierarchy h = hierarchy_of(grid_mesh(7, 6), {2});
  const Csr<double> L(h.levels[0].laplacian);
  const ChebConvShape s{L.rows, 3, 3, 2, 5};
  const Vec x = random_vector(size_t(s.in_size()), 11);
  Vec a(size_t(s.col_size())), b(size_t(s.col_size())), scratch(size_t(s.col_size()));
  cheb_basis(s, L, x.data(), a.data());
  cheb_basis(s, L, x.data(), b.data(), scratch.data());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], b[i], 1e-13) << i;
}
