// The mouth rig on the demo head and on FLAME_sample.ply: lip gap follows the phonemes.
#include "gdpnet/synth/demo_head.h"
#include "gdpnet/io/mesh.h"
#include "gdpnet/synth/mouth_rig.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <set>

using namespace gdpnet;
using namespace gdpnet::articulation;

namespace {
double gap_for(const rig::MouthRig& r, const MatR<float>& V, const Target& a) {
  const MatR<float> v = V + r.displacement(a);
  return r.lip_gap(v.data());
}

void check_rig(const MatR<float>& V, const std::vector<int32_t>& loop, const std::string& what) {
  const rig::MouthRig r(V, loop);
  const double rest = gap_for(r, V, Target{});
  const double open = gap_for(r, V, segment_target("ɑ"));
  const double closed = gap_for(r, V, segment_target("m"));
  // jaw = 1 opens by the configured 15 mm; /ɑ/ (jaw 0.95) by about 14
  Target jaw1{};
  jaw1[kJaw] = 1;
  EXPECT_NEAR(gap_for(r, V, jaw1) - rest, rig::RigConfig{}.jaw_max_opening_m, 2e-4) << what;
  EXPECT_GT(open - rest, 0.012) << what << ": /ɑ/ opens the lips by 12+ mm (got " << (open - rest) * 1e3 << " mm)";
  EXPECT_LT(open - rest, 0.016) << what;
  EXPECT_LT(std::abs(closed), 0.0015) << what << ": /m/ brings the lips together (gap " << closed * 1e3
                                      << " mm, rest " << rest * 1e3 << " mm)";
  // Rounding narrows the mouth, spreading widens it.
  auto width = [&](const Target& a) {
    const MatR<float> v = V + r.displacement(a);
    double xmin = 1e9, xmax = -1e9;
    for (int32_t i : loop) {
      xmin = std::min(xmin, double(v(i, 0)));
      xmax = std::max(xmax, double(v(i, 0)));
    }
    return xmax - xmin;
  };
  EXPECT_LT(width(segment_target("u")), 0.85 * width(Target{})) << what;
  EXPECT_GT(width(segment_target("i")), 1.05 * width(Target{})) << what;
  // Protrusion moves the lips forward; the back of the head never moves.
  const MatR<float> d = r.displacement(segment_target("u"));
  double front = 0;
  for (int32_t i : loop) front += d(i, 2);
  EXPECT_GT(front / double(loop.size()), 0.003) << what;
  const MatR<float> dj = r.displacement(segment_target("ɑ"));
  for (int64_t i = 0; i < V.rows(); ++i)
    if (V(i, 2) < -0.05) {
      ASSERT_LT(dj.row(i).norm(), 1e-6) << what << " vertex " << i;
    }
  EXPECT_FALSE(r.lip_region().empty());
}
}  // namespace

TEST(MouthRig, DemoHead) {
  const mesh::DemoHead h = mesh::make_demo_head();
  check_rig(h.mesh.V, h.mouth_loop, "demo head");
}

TEST(MouthRig, FlameSample) {
  const std::string path = std::string(
#ifdef GDPNET_SHARED_DIR
      GDPNET_SHARED_DIR
#else
      "/work/shared"
#endif
      ) + "/data/flame/FLAME_sample.ply";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "FLAME sample not found at " << path << ": skipping";
  const mesh::Mesh m = mesh::read_mesh(path);
  // The mouth loop: boundary edges (used by one face) near the mouth (y < -0.03, z > 0.02).
  std::map<std::pair<int, int>, int> edges;
  for (int64_t f = 0; f < m.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      int a = m.F(f, k), b = m.F(f, (k + 1) % 3);
      edges[{std::min(a, b), std::max(a, b)}]++;
    }
  std::set<int32_t> loop;
  for (const auto& [e, n] : edges)
    if (n == 1)
      for (int v : {e.first, e.second})
        if (m.V(v, 1) > -0.07 && m.V(v, 1) < -0.03 && m.V(v, 2) > 0.02) loop.insert(v);
  ASSERT_EQ(loop.size(), 32u);
  const std::vector<int32_t> found = rig::find_mouth_loop(m.V, m.F);
  EXPECT_EQ(std::set<int32_t>(found.begin(), found.end()), loop);
  check_rig(m.V, found, "FLAME");
}

TEST(MouthRig, FindsTheDemoHeadsMouth) {
  const mesh::DemoHead h = mesh::make_demo_head();
  std::vector<int32_t> found = rig::find_mouth_loop(h.mesh.V, h.mesh.F), want = h.mouth_loop;
  std::sort(found.begin(), found.end());
  std::sort(want.begin(), want.end());
  EXPECT_EQ(found, want);
  const auto loops = rig::boundary_loops(h.mesh.F);
  ASSERT_EQ(loops.size(), 2u);  // neck (largest) and mouth
  EXPECT_EQ(loops[0].size(), h.neck_loop.size());
  // walking order: consecutive loop vertices share a boundary edge
  for (size_t k = 0; k < loops[1].size(); ++k) {
    const int32_t a = loops[1][k], b = loops[1][(k + 1) % loops[1].size()];
    bool edge = false;
    for (int64_t f = 0; f < h.mesh.F.rows() && !edge; ++f)
      for (int j = 0; j < 3; ++j)
        edge |= (h.mesh.F(f, j) == a && h.mesh.F(f, (j + 1) % 3) == b) || (h.mesh.F(f, j) == b && h.mesh.F(f, (j + 1) % 3) == a);
    EXPECT_TRUE(edge) << k;
  }
}

TEST(MouthRig, NoMouthIsAnError) {
  // A closed tetrahedron has no boundary; an open square has a loop of 4.
  MatR<float> V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  MatR<int32_t> F(4, 3);
  F << 0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3;
  EXPECT_TRUE(rig::boundary_loops(F).empty());
  try {
    rig::find_mouth_loop(V, F);
    FAIL() << "expected InvalidArgument";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("0 boundary loop"), std::string::npos) << e.what();
  }
}

TEST(MouthRig, RefusesBadLoops) {
  const mesh::DemoHead h = mesh::make_demo_head();
  EXPECT_THROW(rig::MouthRig(h.mesh.V, {1, 2, 3}), InvalidArgument);
  EXPECT_THROW(rig::MouthRig(h.mesh.V, {0, 1, 2, 3, 4, 1 << 30}), InvalidArgument);
}
