// The mouth rig on the demo head and on FLAME_sample.ply: lip gap follows the phonemes.
#include "gdpnet/demo_head.h"
#include "gdpnet/mesh.h"
#include "gdpnet/mouth_rig.h"

#include <gtest/gtest.h>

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
  EXPECT_GT(open - rest, 0.008) << what << ": /ɑ/ opens the lips by 8+ mm (got " << (open - rest) * 1e3 << " mm)";
  EXPECT_LT(open - rest, 0.016) << what;
  EXPECT_LT(closed, rest) << what << ": /m/ closes the lips";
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
  check_rig(m.V, std::vector<int32_t>(loop.begin(), loop.end()), "FLAME");
}

TEST(MouthRig, RefusesBadLoops) {
  const mesh::DemoHead h = mesh::make_demo_head();
  EXPECT_THROW(rig::MouthRig(h.mesh.V, {1, 2, 3}), InvalidArgument);
  EXPECT_THROW(rig::MouthRig(h.mesh.V, {0, 1, 2, 3, 4, 1 << 30}), InvalidArgument);
}
