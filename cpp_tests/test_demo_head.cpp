// Tests of gdpnet::mesh::make_demo_head: size, determinism, scale and orientation,
// topology (manifold, oriented, exactly a mouth and a neck boundary loop), geometry
// (no degenerate faces, outward normals, no folds or self-intersections at the face,
// lips standing out of the skin), the region labels (where the lips, brows, eyes,
// irises and pupils are) and a PLY round trip.
#include "gdpnet/synth/demo_head.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include <algorithm>
#include <array>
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
namespace region = gdpnet::mesh;  // the Region values: region::kLips, ...

namespace {

const DemoHead& head() {
  static const DemoHead h = make_demo_head();
  return h;
}

// A denser grid than the default (as ConfigIsValidatedAndScaled uses).
DemoHeadConfig dense_config() {
  DemoHeadConfig cfg;
  cfg.columns = 96;
  cfg.rows = 70;
  return cfg;
}
const DemoHead& dense_head() {
  static const DemoHead h = make_demo_head(dense_config());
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

// Unit normal of face f.
Eigen::Vector3d face_normal(const Mesh& m, Eigen::Index f) {
  const Eigen::Vector3d a = vtx(m, m.F(f, 0)), b = vtx(m, m.F(f, 1)), c = vtx(m, m.F(f, 2));
  return (b - a).cross(c - a).normalized();
}

// Edge neighbours of every vertex.
std::vector<std::set<int32_t>> vertex_neighbours(const Mesh& m) {
  std::vector<std::set<int32_t>> nb(size_t(m.V.rows()));
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      nb[size_t(m.F(f, k))].insert(m.F(f, (k + 1) % 3));
      nb[size_t(m.F(f, (k + 1) % 3))].insert(m.F(f, k));
    }
  return nb;
}

// The mirror image (x -> -x) of vertex v in the grid order (pole, then rows of
// `columns` vertices, column 0 on the midline at the front).
int32_t mirror_vertex(int32_t v, int columns) {
  if (v == 0) return 0;
  const int32_t row = (v - 1) / columns, col = (v - 1) % columns;
  return 1 + row * columns + (columns - col) % columns;
}

// Faces whose centroid lies at the front of the face, where the features are: in
// front of z = 0.015, |x| < 0.065, y in -0.075 .. 0.06.
std::vector<Eigen::Index> feature_faces(const Mesh& m) {
  std::vector<Eigen::Index> out;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    const Eigen::Vector3d c = (vtx(m, m.F(f, 0)) + vtx(m, m.F(f, 1)) + vtx(m, m.F(f, 2))) / 3.0;
    if (c.z() > 0.015 && std::fabs(c.x()) < 0.065 && c.y() > -0.075 && c.y() < 0.06) out.push_back(f);
  }
  return out;
}

// True when segment p-q crosses triangle abc (Moller-Trumbore, strictly inside both).
bool segment_hits_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& a,
                           const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d d = q - p, e1 = b - a, e2 = c - a;
  const Eigen::Vector3d h = d.cross(e2);
  const double det = e1.dot(h);
  if (std::fabs(det) < 1e-18) return false;  // parallel
  const Eigen::Vector3d s = p - a;
  const double u = s.dot(h) / det;
  if (u <= 0.0 || u >= 1.0) return false;
  const Eigen::Vector3d qv = s.cross(e1);
  const double w = d.dot(qv) / det;
  if (w <= 0.0 || u + w >= 1.0) return false;
  const double t = e2.dot(qv) / det;
  return t > 0.0 && t < 1.0;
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
  EXPECT_EQ(a.regions, b.regions);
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

TEST(DemoHead, NoFoldsNearTheFeatures) {
  // Around the eyes, nose and lips every face turns away from the head's centre and
  // agrees in orientation with each neighbour (normals less than 90 degrees apart): a
  // folded or flipped triangle breaks both.
  for (const DemoHead* h : {&head(), &dense_head()}) {
    const Mesh& m = h->mesh;
    const std::vector<Eigen::Index> faces = feature_faces(m);
    ASSERT_GT(faces.size(), 1500u);
    std::set<Eigen::Index> in(faces.begin(), faces.end());
    std::map<std::pair<int32_t, int32_t>, std::vector<Eigen::Index>> edge_faces;
    for (Eigen::Index f : faces) {
      const Eigen::Vector3d c = (vtx(m, m.F(f, 0)) + vtx(m, m.F(f, 1)) + vtx(m, m.F(f, 2))) / 3.0;
      EXPECT_GT(face_normal(m, f).dot((c - Eigen::Vector3d(0, 0, -0.045)).normalized()), 0.1)
          << "face " << f << " at " << c.transpose() << " faces inwards";
    }
    for (Eigen::Index f = 0; f < m.F.rows(); ++f)
      for (int k = 0; k < 3; ++k) {
        const int32_t a = m.F(f, k), b = m.F(f, (k + 1) % 3);
        edge_faces[{std::min(a, b), std::max(a, b)}].push_back(f);
      }
    int pairs = 0;
    for (const auto& [e, fs] : edge_faces) {
      if (fs.size() != 2 || (!in.count(fs[0]) && !in.count(fs[1]))) continue;
      const double dot = face_normal(m, fs[0]).dot(face_normal(m, fs[1]));
      ++pairs;
      EXPECT_GT(dot, 0.0) << "faces " << fs[0] << " and " << fs[1] << " fold over edge " << e.first << "-"
                          << e.second << " at " << vtx(m, e.first).transpose();
    }
    EXPECT_GT(pairs, int(faces.size()));
  }
}

TEST(DemoHead, NoSelfIntersectionsAtTheFront) {
  // No two faces of the front of the face that share no vertex cross each other (lids
  // over the eyeball, the lips across the slit, the nose's wings and nostrils): every
  // edge of one is tested against the other, the pairs found through a 4 mm grid.
  // The crossing test itself: a segment through a triangle, one beside it, one short of it.
  const Eigen::Vector3d ta(0, 0, 0), tb(1, 0, 0), tc(0, 1, 0);
  EXPECT_TRUE(segment_hits_triangle({0.2, 0.2, -1}, {0.2, 0.2, 1}, ta, tb, tc));
  EXPECT_FALSE(segment_hits_triangle({0.8, 0.8, -1}, {0.8, 0.8, 1}, ta, tb, tc));
  EXPECT_FALSE(segment_hits_triangle({0.2, 0.2, 0.5}, {0.2, 0.2, 1}, ta, tb, tc));

  const Mesh& m = head().mesh;
  const std::vector<Eigen::Index> faces = feature_faces(m);
  const double cell = 0.004;
  std::map<std::array<int, 3>, std::vector<size_t>> grid;
  std::vector<Eigen::AlignedBox3d> box(faces.size());
  for (size_t i = 0; i < faces.size(); ++i) {
    for (int k = 0; k < 3; ++k) box[i].extend(vtx(m, m.F(faces[i], k)));
    const Eigen::Vector3d lo = box[i].min() / cell, hi = box[i].max() / cell;
    for (int x = int(std::floor(lo.x())); x <= int(std::floor(hi.x())); ++x)
      for (int y = int(std::floor(lo.y())); y <= int(std::floor(hi.y())); ++y)
        for (int z = int(std::floor(lo.z())); z <= int(std::floor(hi.z())); ++z) grid[{x, y, z}].push_back(i);
  }
  std::set<std::pair<size_t, size_t>> tested;
  int crossings = 0;
  for (const auto& [key, list] : grid)
    for (size_t p = 0; p < list.size(); ++p)
      for (size_t q = p + 1; q < list.size(); ++q) {
        const size_t i = std::min(list[p], list[q]), j = std::max(list[p], list[q]);
        if (!box[i].intersects(box[j]) || !tested.insert({i, j}).second) continue;
        const Eigen::Index fi = faces[i], fj = faces[j];
        bool shared = false;
        for (int a = 0; a < 3; ++a)
          for (int b = 0; b < 3; ++b) shared |= m.F(fi, a) == m.F(fj, b);
        if (shared) continue;
        bool hit = false;
        for (int pass = 0; pass < 2 && !hit; ++pass) {
          const Eigen::Index s = pass == 0 ? fi : fj, t = pass == 0 ? fj : fi;
          for (int k = 0; k < 3 && !hit; ++k)
            hit = segment_hits_triangle(vtx(m, m.F(s, k)), vtx(m, m.F(s, (k + 1) % 3)), vtx(m, m.F(t, 0)),
                                        vtx(m, m.F(t, 1)), vtx(m, m.F(t, 2)));
        }
        if (hit) {
          ++crossings;
          ADD_FAILURE() << "faces " << fi << " and " << fj << " intersect near "
                        << vtx(m, m.F(fi, 0)).transpose();
        }
      }
  EXPECT_GT(tested.size(), faces.size());  // the grid found neighbouring pairs to test
  EXPECT_EQ(crossings, 0);
}

TEST(DemoHead, RegionsLabelEveryVertex) {
  EXPECT_STREQ(gdpnet::mesh::region_name(region::kSkin), "skin");
  EXPECT_STREQ(gdpnet::mesh::region_name(region::kLips), "lips");
  EXPECT_STREQ(gdpnet::mesh::region_name(region::kBrows), "brows");
  EXPECT_STREQ(gdpnet::mesh::region_name(region::kEyeWhite), "eye_white");
  EXPECT_STREQ(gdpnet::mesh::region_name(region::kIris), "iris");
  EXPECT_STREQ(gdpnet::mesh::region_name(region::kPupil), "pupil");
  EXPECT_THROW(gdpnet::mesh::region_name(-1), gdpnet::InvalidArgument);
  EXPECT_THROW(gdpnet::mesh::region_name(gdpnet::mesh::kNumRegions), gdpnet::InvalidArgument);
  DemoHeadConfig big;
  big.scale = 2.0f;
  for (const DemoHeadConfig& cfg : {DemoHeadConfig{}, dense_config(), big}) {
    const DemoHead h = make_demo_head(cfg);
    ASSERT_EQ(int64_t(h.regions.size()), h.mesh.V.rows());
    std::vector<int> count(gdpnet::mesh::kNumRegions, 0);
    for (uint8_t r : h.regions) {
      ASSERT_LT(int(r), gdpnet::mesh::kNumRegions);
      ++count[r];
    }
    for (int r = 0; r < gdpnet::mesh::kNumRegions; ++r)
      EXPECT_GT(count[size_t(r)], 0) << gdpnet::mesh::region_name(r) << " is empty (" << cfg.columns << " columns)";
    EXPECT_GT(count[region::kSkin], int(0.9 * double(h.regions.size())));  // the features are small
    EXPECT_GE(count[region::kPupil], 2);                                    // one per eye at least
    EXPECT_GT(count[region::kIris], count[region::kPupil]);
  }
  EXPECT_EQ(make_demo_head(big).regions, head().regions);  // scale changes no label
}

TEST(DemoHead, RegionsAreMirrorSymmetric) {
  const DemoHead& h = head();
  const DemoHeadConfig cfg;
  for (int32_t v = 0; v < int32_t(h.mesh.V.rows()); ++v) {
    const int32_t w = mirror_vertex(v, cfg.columns);
    ASSERT_NEAR(h.mesh.V(w, 0), -h.mesh.V(v, 0), 1e-6f) << v;  // the mirror image vertex
    ASSERT_NEAR(h.mesh.V(w, 1), h.mesh.V(v, 1), 1e-6f) << v;
    EXPECT_EQ(h.regions[size_t(w)], h.regions[size_t(v)]) << "vertex " << v << " and its mirror image " << w;
  }
}

TEST(DemoHead, LipsSurroundTheMouthLoop) {
  const DemoHead& h = head();
  const Mesh& m = h.mesh;
  const DemoHeadConfig cfg;
  double loop_top = -1e9, loop_bottom = 1e9;
  for (int32_t v : h.mouth_loop) {
    EXPECT_EQ(h.regions[size_t(v)], region::kLips) << "mouth loop vertex " << v;
    loop_top = std::max(loop_top, double(m.V(v, 1)));
    loop_bottom = std::min(loop_bottom, double(m.V(v, 1)));
  }
  const std::set<int32_t> lip_set(h.lip_vertices.begin(), h.lip_vertices.end());
  int upper = 0, lower = 0;
  for (int32_t v = 0; v < int32_t(m.V.rows()); ++v) {
    if (h.regions[size_t(v)] != region::kLips) continue;
    const Eigen::Vector3d p = vtx(m, v);
    EXPECT_TRUE(lip_set.count(v)) << "lip-coloured vertex " << v << " is not in lip_vertices";
    EXPECT_LT(std::fabs(p.x()), cfg.mouth_half_width + 0.003) << v;
    EXPECT_NEAR(p.y(), cfg.mouth_y, 0.012) << v;
    EXPECT_GT(p.z(), 0.03) << v;
    upper += p.y() > loop_top;
    lower += p.y() < loop_bottom;
  }
  // A red upper and a fuller lower lip beyond the slit's edges, across the mouth.
  EXPECT_GE(upper, 7);
  EXPECT_GT(lower, upper);
}

TEST(DemoHead, EyesHaveWhiteIrisAndPupilLookingForward) {
  const DemoHead& h = head();
  const Mesh& m = h.mesh;
  const auto nb = vertex_neighbours(m);
  Eigen::Index tip = 0;
  m.V.col(2).maxCoeff(&tip);
  auto is_eye = [&](int32_t v) {
    const uint8_t r = h.regions[size_t(v)];
    return r == region::kEyeWhite || r == region::kIris || r == region::kPupil;
  };
  // Vertex normals, for the gaze.
  std::vector<Eigen::Vector3d> vn(size_t(m.V.rows()), Eigen::Vector3d::Zero());
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    const Eigen::Vector3d a = vtx(m, m.F(f, 0)), b = vtx(m, m.F(f, 1)), c = vtx(m, m.F(f, 2));
    for (int k = 0; k < 3; ++k) vn[size_t(m.F(f, k))] += (b - a).cross(c - a);
  }
  for (int side : {1, -1}) {
    std::vector<int32_t> pupil, iris, white;
    for (int32_t v = 0; v < int32_t(m.V.rows()); ++v) {
      if (side * m.V(v, 0) <= 0.0f) continue;
      const uint8_t r = h.regions[size_t(v)];
      if (r == region::kPupil) pupil.push_back(v);
      if (r == region::kIris) iris.push_back(v);
      if (r == region::kEyeWhite) white.push_back(v);
    }
    ASSERT_FALSE(pupil.empty()) << "side " << side;
    ASSERT_GE(iris.size(), 4u) << "side " << side;
    ASSERT_GE(white.size(), 4u) << "side " << side;
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int32_t v : pupil) c += vtx(m, v) / double(pupil.size());
    // Where an eye is: beside the nose's bridge, above its tip, in front.
    EXPECT_GT(side * c.x(), 0.022);
    EXPECT_LT(side * c.x(), 0.042);
    EXPECT_GT(c.y(), m.V(tip, 1) + 0.02);
    EXPECT_LT(c.y(), 0.04);
    EXPECT_GT(c.z(), 0.03);
    // The pupil lies in the iris, the iris in the white, the white between the lids:
    // the pupil's neighbours are iris; the eye's neighbours are eye or skin (lids).
    for (int32_t v : pupil) {
      for (int32_t w : nb[size_t(v)])
        EXPECT_TRUE(h.regions[size_t(w)] == region::kIris || h.regions[size_t(w)] == region::kPupil)
            << "pupil vertex " << v << " borders " << gdpnet::mesh::region_name(h.regions[size_t(w)]);
      // Looking forward: the surface at the pupil faces the front.
      EXPECT_GT(vn[size_t(v)].normalized().z(), 0.8) << v;
    }
    for (const auto* set : {&iris, &white})
      for (int32_t v : *set) {
        EXPECT_LT((vtx(m, v) - c).norm(), 0.016) << v;
        for (int32_t w : nb[size_t(v)])
          EXPECT_TRUE(is_eye(w) || h.regions[size_t(w)] == region::kSkin)
              << "eye vertex " << v << " borders " << gdpnet::mesh::region_name(h.regions[size_t(w)]);
      }
    for (int32_t v : iris) EXPECT_LT((vtx(m, v) - c).norm(), 0.008) << v;
    // White on both sides of the iris, reaching about as far on each: the iris is
    // centred in the opening.
    int inner = 0, outer = 0;
    double reach_in = 0.0, reach_out = 0.0;
    for (int32_t v : white) {
      const double dx = side * (m.V(v, 0) - c.x());
      (dx < 0.0 ? inner : outer) += 1;
      reach_in = std::max(reach_in, -dx);
      reach_out = std::max(reach_out, dx);
    }
    EXPECT_GE(inner, 2);
    EXPECT_GE(outer, 2);
    EXPECT_NEAR(reach_in, reach_out, 0.004);
  }
}

TEST(DemoHead, BrowsArchAboveTheEyes) {
  const DemoHead& h = head();
  const Mesh& m = h.mesh;
  const auto nb = vertex_neighbours(m);
  for (int side : {1, -1}) {
    double eye_top = -1e9, eye_lo = 1e9, eye_hi = -1e9, brow_lo = 1e9, brow_hi = -1e9, brow_bottom = 1e9;
    int brows = 0;
    for (int32_t v = 0; v < int32_t(m.V.rows()); ++v) {
      if (side * m.V(v, 0) <= 0.0f) continue;
      const uint8_t r = h.regions[size_t(v)];
      const double ax = std::fabs(m.V(v, 0)), y = m.V(v, 1);
      if (r == region::kEyeWhite || r == region::kIris || r == region::kPupil) {
        eye_top = std::max(eye_top, y);
        eye_lo = std::min(eye_lo, ax);
        eye_hi = std::max(eye_hi, ax);
      }
      if (r == region::kBrows) {
        ++brows;
        brow_lo = std::min(brow_lo, ax);
        brow_hi = std::max(brow_hi, ax);
        brow_bottom = std::min(brow_bottom, y);
        for (int32_t w : nb[size_t(v)])
          EXPECT_TRUE(h.regions[size_t(w)] == region::kBrows || h.regions[size_t(w)] == region::kSkin)
              << "brow vertex " << v << " borders " << gdpnet::mesh::region_name(h.regions[size_t(w)]);
      }
    }
    ASSERT_GT(brows, 8) << "side " << side;
    EXPECT_GT(brow_bottom, eye_top + 0.005);  // a lid between them
    EXPECT_LT(brow_bottom, eye_top + 0.025);
    EXPECT_LE(brow_lo, eye_lo);  // the brow spans the eye
    EXPECT_GE(brow_hi, eye_hi);
  }
}

TEST(DemoHead, LipsStandOutFromTheSkinAroundThem) {
  // A smooth surface (z as a polynomial, even in x, fitted by least squares) through
  // the skin 3 to 10 mm around the lips: the red of the lips stands in front of it
  // by 3 mm or more on average and by 1.2 mm at least everywhere, and the slit's
  // edges are in front of it too (full lips, not a cut in a bulge).
  const DemoHead& h = head();
  const Mesh& m = h.mesh;
  std::vector<int32_t> lips;
  for (int32_t v = 0; v < int32_t(m.V.rows()); ++v)
    if (h.regions[size_t(v)] == region::kLips) lips.push_back(v);
  ASSERT_GT(lips.size(), 20u);
  auto basis = [](const Eigen::Vector3d& p) {
    const double x2 = p.x() * p.x();
    Eigen::Matrix<double, 1, 6> b;
    b << 1.0, x2, p.y(), p.y() * p.y(), x2 * p.y(), x2 * x2;
    return b;
  };
  std::vector<Eigen::Vector3d> ring;
  for (int32_t v = 0; v < int32_t(m.V.rows()); ++v) {
    if (h.regions[size_t(v)] != region::kSkin || m.V(v, 2) <= 0.0f) continue;
    double d = 1e9;
    for (int32_t w : lips) d = std::min(d, (vtx(m, v) - vtx(m, w)).norm());
    if (d > 0.003 && d < 0.010) ring.push_back(vtx(m, v));
  }
  ASSERT_GT(ring.size(), 30u);
  Eigen::MatrixXd A(Eigen::Index(ring.size()), 6);
  Eigen::VectorXd z(Eigen::Index(ring.size()));
  for (size_t i = 0; i < ring.size(); ++i) {
    A.row(Eigen::Index(i)) = basis(ring[i]);
    z(Eigen::Index(i)) = ring[i].z();
  }
  const Eigen::VectorXd coef = A.colPivHouseholderQr().solve(z);
  const double rms = std::sqrt((A * coef - z).squaredNorm() / double(ring.size()));
  EXPECT_LT(rms, 0.0015);  // the skin around is smooth: the fit describes it
  const std::set<int32_t> loop(h.mouth_loop.begin(), h.mouth_loop.end());
  double sum = 0.0, least = 1e9, loop_sum = 0.0;
  int n = 0;
  for (int32_t v : lips) {
    const double above = vtx(m, v).z() - basis(vtx(m, v)).dot(coef);
    if (loop.count(v)) {
      loop_sum += above;
      continue;
    }
    sum += above;
    least = std::min(least, above);
    ++n;
  }
  ASSERT_GT(n, 10);
  EXPECT_GT(sum / n, 0.003);
  EXPECT_GT(least, 0.0012);
  EXPECT_GT(loop_sum / double(h.mouth_loop.size()), 0.0005);
}
