// Tests of gdpnet::mesh::make_demo_head: size, determinism, scale and orientation,
// topology (manifold, oriented, exactly a mouth and a neck boundary loop), geometry
// (no degenerate faces, outward normals) and a PLY round trip.
#include "gdpnet/synth/demo_head.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <unistd.h>
#include <utility>
#include <vector>

namespace fs = std::filesystem;
using gdpnet::mesh::DemoHead;
using gdpnet::mesh::DemoHeadConfig;
using gdpnet::mesh::make_demo_head;
using gdpnet::mesh::Mesh;

namespace {

const DemoHead& head() {
  static const DemoHead h = make_demo_head();
  return h;
}

Eigen::Vector3d vtx(const Mesh& m, int32_t i) { return m.V.row(i).cast<double>().transpose(); }

// Directed edge -> number of faces using it in that direction.
std::map<std::pair<int32_t, int32_t>, int> directed_edges(const Mesh& m) {
  std::map<std::pair<int32_t, int32_t>, int> e;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) ++e[{m.F(f, k), m.F(f, (k + 1) % 3)}];
  return e;
}

// Boundary loops, each in the direction of its boundary half-edges.
std::vector<std::vector<int32_t>> boundary_loops(const Mesh& m) {
  const auto e = directed_edges(m);
  std::map<int32_t, int32_t> next;  // boundary edge a->b with no b->a
  for (const auto& [ab, n] : e)
    if (!e.count({ab.second, ab.first})) {
      EXPECT_EQ(next.count(ab.first), 0u) << "vertex " << ab.first << " starts two boundary edges";
      next[ab.first] = ab.second;
    }
  std::vector<std::vector<int32_t>> loops;
  std::set<int32_t> seen;
  for (const auto& [start, unused] : next) {
    if (seen.count(start)) continue;
    std::vector<int32_t> loop;
    int32_t v = start;
    while (!seen.count(v)) {
      seen.insert(v);
      loop.push_back(v);
      auto it = next.find(v);
      if (it == next.end()) {
        ADD_FAILURE() << "open boundary chain at " << v;
        break;
      }
      v = it->second;
    }
    EXPECT_EQ(v, start) << "boundary chain does not close";
    loops.push_back(loop);
  }
  return loops;
}

// True when `a` and `b` are the same cyclic sequence, in either direction.
bool same_cycle(std::vector<int32_t> a, const std::vector<int32_t>& b) {
  if (a.size() != b.size() || a.empty()) return false;
  for (int dir = 0; dir < 2; ++dir) {
    for (size_t s = 0; s < a.size(); ++s) {
      bool ok = true;
      for (size_t i = 0; i < a.size() && ok; ++i) ok = a[(s + i) % a.size()] == b[i];
      if (ok) return true;
    }
    std::reverse(a.begin(), a.end());
  }
  return false;
}

}  // namespace

TEST(DemoHead, VertexCountInRange) {
  const Mesh& m = head().mesh;
  EXPECT_GE(m.V.rows(), 4500);
  EXPECT_LE(m.V.rows(), 5500);
  EXPECT_EQ(m.V.cols(), 3);
  EXPECT_EQ(m.F.cols(), 3);
  const DemoHeadConfig cfg;
  EXPECT_EQ(m.V.rows(), 1 + int64_t(cfg.rows) * cfg.columns);
  EXPECT_GT(m.F.rows(), 2 * m.V.rows() - 200);
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      ASSERT_GE(m.F(f, k), 0);
      ASSERT_LT(m.F(f, k), m.V.rows());
    }
}

TEST(DemoHead, Deterministic) {
  const DemoHead a = make_demo_head(), b = make_demo_head();
  EXPECT_TRUE(a.mesh.V == b.mesh.V);  // bit-identical
  EXPECT_TRUE(a.mesh.F == b.mesh.F);
  EXPECT_EQ(a.mouth_loop, b.mouth_loop);
  EXPECT_EQ(a.lip_vertices, b.lip_vertices);
  EXPECT_EQ(a.neck_loop, b.neck_loop);
}

TEST(DemoHead, FiniteAndFlameSizedBoundingBox) {
  const Mesh& m = head().mesh;
  ASSERT_TRUE(m.V.allFinite());
  const Eigen::RowVector3f lo = m.V.colwise().minCoeff(), hi = m.V.colwise().maxCoeff();
  // Width 0.16 .. 0.20 (with ears), symmetric about x = 0.
  EXPECT_GT(hi(0) - lo(0), 0.15f);
  EXPECT_LT(hi(0) - lo(0), 0.21f);
  EXPECT_NEAR(hi(0), -lo(0), 1e-5f);
  // Crown about 0.13 above the origin, neck stump down to -0.18.
  EXPECT_NEAR(hi(1), 0.135f, 0.01f);
  EXPECT_NEAR(lo(1), -0.18f, 0.01f);
  // Depth: nose tip at z ~ 0.07 .. 0.085, back of the head at about -0.16.
  EXPECT_GT(hi(2), 0.065f);
  EXPECT_LT(hi(2), 0.09f);
  EXPECT_GT(lo(2), -0.18f);
  EXPECT_LT(lo(2), -0.13f);
  // The frontmost point is the nose tip: on the midline, at about y = -0.01.
  Eigen::Index tip = 0;
  m.V.col(2).maxCoeff(&tip);
  EXPECT_LT(std::fabs(m.V(tip, 0)), 0.004f);
  EXPECT_NEAR(m.V(tip, 1), -0.008f, 0.01f);
  // Head (crown to chin, above the neck) about 0.23 tall: the chin is the lowest
  // point of the front (z > 0.02) of the face.
  float chin = 1.0f;
  for (Eigen::Index i = 0; i < m.V.rows(); ++i)
    if (m.V(i, 2) > 0.02f) chin = std::min(chin, m.V(i, 1));
  EXPECT_NEAR(hi(1) - chin, 0.23f, 0.02f);
}

TEST(DemoHead, ManifoldAndConsistentlyOriented) {
  const Mesh& m = head().mesh;
  const auto e = directed_edges(m);
  int interior = 0, boundary = 0;
  for (const auto& [ab, n] : e) {
    ASSERT_EQ(n, 1) << "directed edge " << ab.first << "->" << ab.second << " used " << n
                    << " times (inconsistent orientation or non-manifold)";
    if (e.count({ab.second, ab.first}))
      ++interior;
    else
      ++boundary;
  }
  EXPECT_EQ(interior % 2, 0);
  EXPECT_GT(interior, 0);
  EXPECT_GT(boundary, 0);
  // Every vertex is used, and its faces form one fan (a disk or a half-disk).
  std::vector<std::vector<std::pair<int32_t, int32_t>>> around(size_t(m.V.rows()));
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      around[size_t(m.F(f, k))].push_back({m.F(f, (k + 1) % 3), m.F(f, (k + 2) % 3)});
  for (size_t v = 0; v < around.size(); ++v) {
    ASSERT_FALSE(around[v].empty()) << "isolated vertex " << v;
    std::map<int32_t, int32_t> next;
    for (const auto& [a, b] : around[v]) next[a] = b;
    std::set<int32_t> starts;
    for (const auto& [a, b] : around[v]) starts.insert(a);
    std::set<int32_t> ends;
    for (const auto& [a, b] : around[v]) ends.insert(b);
    int32_t first = around[v][0].first;
    for (const auto& [a, b] : around[v])
      if (!ends.count(a)) first = a;  // start of a half-disk fan
    size_t steps = 0;
    int32_t w = first;
    while (next.count(w) && steps <= around[v].size()) {
      w = next[w];
      ++steps;
      if (w == first) break;
    }
    EXPECT_EQ(steps, around[v].size()) << "vertex " << v << " has a non-manifold fan";
  }
}

TEST(DemoHead, NoDegenerateTriangles) {
  const Mesh& m = head().mesh;
  double min_area = 1e9, min_edge = 1e9;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    const Eigen::Vector3d a = vtx(m, m.F(f, 0)), b = vtx(m, m.F(f, 1)), c = vtx(m, m.F(f, 2));
    ASSERT_NE(m.F(f, 0), m.F(f, 1));
    ASSERT_NE(m.F(f, 1), m.F(f, 2));
    ASSERT_NE(m.F(f, 0), m.F(f, 2));
    min_area = std::min(min_area, 0.5 * (b - a).cross(c - a).norm());
    min_edge = std::min({min_edge, (b - a).norm(), (c - b).norm(), (a - c).norm()});
  }
  EXPECT_GT(min_area, 1e-8);  // m^2; the faces are about 2e-5 m^2
  EXPECT_GT(min_edge, 2e-4);  // 0.2 mm
}

TEST(DemoHead, ExactlyMouthAndNeckBoundaryLoops) {
  const DemoHead& h = head();
  const auto loops = boundary_loops(h.mesh);
  ASSERT_EQ(loops.size(), 2u);
  int mouth = -1, neck = -1;
  for (int i = 0; i < 2; ++i) {
    if (same_cycle(loops[size_t(i)], h.mouth_loop)) mouth = i;
    if (same_cycle(loops[size_t(i)], h.neck_loop)) neck = i;
  }
  ASSERT_GE(mouth, 0) << "mouth_loop is not one of the boundary loops";
  ASSERT_GE(neck, 0) << "neck_loop is not one of the boundary loops";
  EXPECT_NE(mouth, neck);
  // The mouth loop visits distinct vertices, about as many as FLAME's 32.
  std::set<int32_t> distinct(h.mouth_loop.begin(), h.mouth_loop.end());
  EXPECT_EQ(distinct.size(), h.mouth_loop.size());
  EXPECT_GE(h.mouth_loop.size(), 16u);
  EXPECT_LE(h.mouth_loop.size(), 48u);
  // The neck loop lies at the bottom.
  for (int32_t v : h.neck_loop) EXPECT_NEAR(h.mesh.V(v, 1), -0.18f, 0.005f);
}

TEST(DemoHead, MouthInFrontBelowTheNose) {
  const DemoHead& h = head();
  const Mesh& m = h.mesh;
  Eigen::Index tip = 0;
  const float zmax = m.V.col(2).maxCoeff(&tip);
  Eigen::Vector3d lo(1e9, 1e9, 1e9), hi(-1e9, -1e9, -1e9), mean = Eigen::Vector3d::Zero();
  for (int32_t v : h.mouth_loop) {
    const Eigen::Vector3d p = vtx(m, v);
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
    mean += p / double(h.mouth_loop.size());
  }
  // Like FLAME's loop (y -0.057 .. -0.039, z 0.033 .. 0.043): in front, below the nose.
  EXPECT_GT(lo.z(), 0.02);
  EXPECT_GT(mean.z(), 0.5 * zmax);
  EXPECT_LT(hi.y(), m.V(tip, 1) - 0.02);
  EXPECT_NEAR(mean.y(), -0.050, 0.006);
  EXPECT_NEAR(mean.x(), 0.0, 1e-4);
  EXPECT_GT(hi.x() - lo.x(), 0.03);  // a mouth-wide slit
  EXPECT_LT(hi.x() - lo.x(), 0.07);
  EXPECT_LT(hi.y() - lo.y(), 0.01);  // and a thin one
  // Every mouth-loop vertex is a lip vertex; the lips are near the loop.
  const std::set<int32_t> lips(h.lip_vertices.begin(), h.lip_vertices.end());
  EXPECT_TRUE(std::is_sorted(h.lip_vertices.begin(), h.lip_vertices.end()));
  EXPECT_EQ(lips.size(), h.lip_vertices.size());
  for (int32_t v : h.mouth_loop) EXPECT_TRUE(lips.count(v)) << v;
  EXPECT_GT(h.lip_vertices.size(), 2 * h.mouth_loop.size());
  for (int32_t v : h.lip_vertices) {
    const Eigen::Vector3d p = vtx(m, v);
    EXPECT_LT((p - mean).norm(), 0.045) << v;
    EXPECT_GT(p.z(), 0.0) << v;
  }
}

TEST(DemoHead, NormalsPointOutward) {
  const DemoHead& h = head();
  const Mesh& m = h.mesh;
  // Signed volume about a point of the neck loop's plane: the missing neck cap then
  // adds nothing; the small mouth slit changes it by little.
  Eigen::Vector3d o = Eigen::Vector3d::Zero();
  for (int32_t v : h.neck_loop) o += vtx(m, v) / double(h.neck_loop.size());
  double vol = 0.0;
  int outward = 0;
  const Eigen::Vector3d centre(0.0, 0.0, -0.045);
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    const Eigen::Vector3d a = vtx(m, m.F(f, 0)), b = vtx(m, m.F(f, 1)), c = vtx(m, m.F(f, 2));
    vol += (a - o).dot((b - o).cross(c - o)) / 6.0;
    const Eigen::Vector3d n = (b - a).cross(c - a);
    Eigen::Vector3d r = (a + b + c) / 3.0 - centre;
    if (r.y() < -0.06) r.y() = 0.0;  // neck: outward is horizontal
    if (n.dot(r) > 0.0) ++outward;
  }
  // A head of about 4 litres (FLAME's head and neck: about 5).
  EXPECT_GT(vol, 2.5e-3);
  EXPECT_LT(vol, 7e-3);
  EXPECT_GT(outward, int(0.97 * double(m.F.rows())));
}

TEST(DemoHead, ConfigIsValidatedAndScaled) {
  DemoHeadConfig bad;
  bad.columns = 25;
  EXPECT_THROW(make_demo_head(bad), gdpnet::InvalidArgument);
  bad = DemoHeadConfig{};
  bad.scale = 0.0f;
  EXPECT_THROW(make_demo_head(bad), gdpnet::InvalidArgument);
  bad = DemoHeadConfig{};
  bad.mouth_corner_gap = 2.0f * bad.mouth_gap;
  EXPECT_THROW(make_demo_head(bad), gdpnet::InvalidArgument);

  DemoHeadConfig big;
  big.scale = 2.0f;
  const DemoHead b = make_demo_head(big);
  ASSERT_EQ(b.mesh.V.rows(), head().mesh.V.rows());
  EXPECT_TRUE(b.mesh.F == head().mesh.F);
  EXPECT_TRUE(b.mesh.V.isApprox(2.0f * head().mesh.V, 1e-6f));
  EXPECT_EQ(b.mouth_loop, head().mouth_loop);

  DemoHeadConfig dense;
  dense.columns = 96;
  dense.rows = 70;
  const DemoHead d = make_demo_head(dense);
  EXPECT_EQ(d.mesh.V.rows(), 1 + 96 * 70);
  EXPECT_EQ(boundary_loops(d.mesh).size(), 2u);
  EXPECT_TRUE(same_cycle(boundary_loops(d.mesh)[0], d.mouth_loop) ||
              same_cycle(boundary_loops(d.mesh)[1], d.mouth_loop));
}

TEST(DemoHead, PlyRoundTripKeepsOrder) {
  const fs::path dir =
      fs::temp_directory_path() / ("gdpnet_test_demo_head_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / "head.ply").string();
  const Mesh& m = head().mesh;
  gdpnet::mesh::write_mesh(path, m);
  const Mesh r = gdpnet::mesh::read_mesh(path);
  EXPECT_TRUE(r.V == m.V);
  EXPECT_TRUE(r.F == m.F);
  std::error_code ec;
  fs::remove_all(dir, ec);
}
