// Tests of gdpnet::mesh: PLY/OBJ read and write, OBJ sequences.
#include "gdpnet/io/mesh.h"

#include <gtest/gtest.h>

#include "concurrent_writes.h"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <unistd.h>
#include <vector>

#ifdef GDPNET_SHARED_DIR
static const char* kSharedDir = GDPNET_SHARED_DIR;
#else
static const char* kSharedDir = "/work/shared";
#endif

namespace fs = std::filesystem;
using gdpnet::FormatError;
using gdpnet::mesh::Mesh;

namespace {

fs::path tmp_dir() {
  static fs::path d = [] {
    fs::path p = fs::temp_directory_path() / ("gdpnet_test_mesh_" + std::to_string(::getpid()));
    fs::create_directories(p);
    return p;
  }();
  return d;
}

std::string tmp(const std::string& name) { return (tmp_dir() / name).string(); }

void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream o(path, std::ios::binary);
  o.write(bytes.data(), std::streamsize(bytes.size()));
}

std::string read_bytes(const std::string& path) {
  std::ifstream i(path, std::ios::binary);
  std::stringstream ss;
  ss << i.rdbuf();
  return ss.str();
}

// A 3 x 3 grid of vertices (8 triangles) with awkward float values, plus one
// isolated vertex at the end.
Mesh grid_mesh() {
  Mesh m;
  m.V.resize(10, 3);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      const int i = 3 * r + c;
      m.V(i, 0) = 0.1f * float(c) + 1e-7f * float(i);
      m.V(i, 1) = -0.3f * float(r) / 7.0f;
      m.V(i, 2) = std::nextafter(float(i) / 3.0f, 100.0f);
    }
  m.V.row(9) << 12345.678f, -1e-30f, 3.4e38f;
  m.F.resize(8, 3);
  int f = 0;
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 2; ++c) {
      const int a = 3 * r + c, b = a + 1, d = a + 3, e = a + 4;
      m.F.row(f++) << a, b, e;
      m.F.row(f++) << a, e, d;
    }
  return m;
}

void expect_same(const Mesh& a, const Mesh& b) {
  ASSERT_EQ(a.V.rows(), b.V.rows());
  ASSERT_EQ(a.V.cols(), 3);
  ASSERT_EQ(b.V.cols(), 3);
  EXPECT_EQ(0, std::memcmp(a.V.data(), b.V.data(), sizeof(float) * size_t(a.V.size())))
      << "vertex positions differ bitwise";
  ASSERT_EQ(a.F.rows(), b.F.rows());
  EXPECT_TRUE(a.F == b.F) << "faces differ";
}

template <typename Fn>
void expect_format_error(Fn fn, const std::string& needle) {
  try {
    fn();
    ADD_FAILURE() << "no FormatError (expected one containing '" << needle << "')";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
        << "message: " << e.what() << " lacks '" << needle << "'";
  }
}

}  // namespace

TEST(Mesh, RoundTripPlyBitExact) {
  const Mesh m = grid_mesh();
  const std::string p = tmp("grid.ply");
  gdpnet::mesh::write_mesh(p, m);
  EXPECT_NE(read_bytes(p).find("binary_little_endian"), std::string::npos);
  expect_same(m, gdpnet::mesh::read_mesh(p));
}

TEST(Mesh, RoundTripObjExact) {
  const Mesh m = grid_mesh();
  const std::string p = tmp("grid.obj");
  gdpnet::mesh::write_mesh(p, m);
  expect_same(m, gdpnet::mesh::read_mesh(p));
}

TEST(Mesh, QuadIsFanTriangulatedAndAsciiPlyRead) {
  const std::string p = tmp("quad.ply");
  write_bytes(p,
              "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
              "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
              "end_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n5 5 5\n4 0 1 2 3\n");
  const Mesh m = gdpnet::mesh::read_mesh(p);
  ASSERT_EQ(m.V.rows(), 5);
  EXPECT_EQ(m.V(4, 2), 5.0f);
  ASSERT_EQ(m.F.rows(), 2);
  EXPECT_EQ(m.F(0, 0), 0);
  EXPECT_EQ(m.F(0, 1), 1);
  EXPECT_EQ(m.F(0, 2), 2);
  EXPECT_EQ(m.F(1, 0), 0);
  EXPECT_EQ(m.F(1, 1), 2);
  EXPECT_EQ(m.F(1, 2), 3);
}

TEST(Mesh, FlameSampleOrderKept) {
  const std::string path = std::string(kSharedDir) + "/data/flame/FLAME_sample.ply";
  if (!fs::exists(path)) GTEST_SKIP() << "FLAME sample not found at " << path << ": skipping";

  // Independent parse of the binary header and the first vertices.
  const std::string bytes = read_bytes(path);
  const size_t end = bytes.find("end_header\n");
  ASSERT_NE(end, std::string::npos);
  const std::string header = bytes.substr(0, end);
  ASSERT_NE(header.find("format binary_little_endian 1.0"), std::string::npos);
  ASSERT_NE(header.find("element vertex 5023\nproperty float x\nproperty float y\n"
                        "property float z\nelement face"),
            std::string::npos)
      << "unexpected header layout";
  const size_t data = end + std::strlen("end_header\n");
  ASSERT_GE(bytes.size(), data + 5023 * 12);
  float raw[5023 * 3];
  std::memcpy(raw, bytes.data() + data, sizeof raw);

  const Mesh m = gdpnet::mesh::read_mesh(path);
  ASSERT_EQ(m.V.rows(), 5023);
  ASSERT_EQ(m.F.rows(), 9976);
  EXPECT_EQ(0, std::memcmp(raw, m.V.data(), sizeof raw)) << "vertex order or values changed";
  for (int i = 0; i < 5; ++i)
    for (int k = 0; k < 3; ++k) EXPECT_EQ(m.V(i, k), raw[3 * i + k]) << i << "," << k;
  // First face from the file: uchar count 3, then three int32.
  const size_t f0 = data + 5023 * 12;
  ASSERT_EQ(static_cast<unsigned char>(bytes[f0]), 3);
  int32_t idx[3];
  std::memcpy(idx, bytes.data() + f0 + 1, sizeof idx);
  EXPECT_EQ(m.F(0, 0), idx[0]);
  EXPECT_EQ(m.F(0, 1), idx[1]);
  EXPECT_EQ(m.F(0, 2), idx[2]);

  for (const char* ext : {".ply", ".obj"}) {
    const std::string p = tmp(std::string("flame_rt") + ext);
    gdpnet::mesh::write_mesh(p, m);
    SCOPED_TRACE(ext);
    expect_same(m, gdpnet::mesh::read_mesh(p));
  }
}

TEST(Mesh, BadFiles) {
  using gdpnet::mesh::read_mesh;
  expect_format_error([] { read_mesh(tmp("does_not_exist.ply")); }, "file not found");

  write_bytes(tmp("empty.ply"), "");
  expect_format_error([] { read_mesh(tmp("empty.ply")); }, "empty file");

  write_bytes(tmp("x.stl"), "solid\n");
  expect_format_error([] { read_mesh(tmp("x.stl")); }, "unsupported extension");

  const char garbage[] = "\x01\x02garbage\x00\xff\xfe bytes";  // holds a NUL: sizeof, not strlen
  write_bytes(tmp("garbage.ply"), std::string(garbage, sizeof garbage - 1));
  expect_format_error([] { read_mesh(tmp("garbage.ply")); }, "not a PLY file");

  // Truncated binary PLY: a valid file cut in the middle of its vertex block.
  const std::string good = tmp("trunc_src.ply");
  gdpnet::mesh::write_mesh(good, grid_mesh());
  const std::string b = read_bytes(good);
  write_bytes(tmp("trunc.ply"), b.substr(0, b.find("end_header\n") + 11 + 50));
  expect_format_error([] { read_mesh(tmp("trunc.ply")); }, "truncated binary PLY");
  // Cut inside the face block.
  write_bytes(tmp("trunc2.ply"), b.substr(0, b.size() - 5));
  expect_format_error([] { read_mesh(tmp("trunc2.ply")); }, "truncated binary PLY");

  // A damaged format line is refused by the header scan: OpenMesh's reader would loop on a
  // version it cannot parse (one changed byte of "1.0" made it spin for minutes).
  const size_t version = b.find("format binary_little_endian 1.0") + 28;
  for (const char c : {'x', '.', 'A', '\0'}) {
    std::string bad = b;
    bad[version] = c;
    write_bytes(tmp("version.ply"), bad);
    expect_format_error([] { read_mesh(tmp("version.ply")); },
                        c == '\0' ? "contains a NUL byte" : "unsupported PLY version");
  }
  std::string nul_count = b;
  nul_count[b.find("element face ") + 13] = '\0';  // "element face <NUL>": an empty count
  write_bytes(tmp("nulcount.ply"), nul_count);
  expect_format_error([] { read_mesh(tmp("nulcount.ply")); }, "contains a NUL byte");
  std::string extra = b;
  extra.insert(version + 3, " 2");
  write_bytes(tmp("format3.ply"), extra);
  expect_format_error([] { read_mesh(tmp("format3.ply")); }, "malformed PLY format line");

  write_bytes(tmp("range.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
  expect_format_error([] { read_mesh(tmp("range.obj")); }, "out of range");

  write_bytes(tmp("nan.obj"), "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
  expect_format_error([] { read_mesh(tmp("nan.obj")); }, "non-finite");

  write_bytes(tmp("novert.obj"), "# nothing\n");
  expect_format_error([] { read_mesh(tmp("novert.obj")); }, "no vertices");

  // NaN in a binary PLY.
  Mesh m = grid_mesh();
  const std::string np = tmp("nan_src.ply");
  gdpnet::mesh::write_mesh(np, m);
  std::string nb = read_bytes(np);
  const float qnan = std::nanf("");
  std::memcpy(&nb[nb.find("end_header\n") + 11 + 4], &qnan, 4);
  write_bytes(tmp("nan.ply"), nb);
  expect_format_error([] { read_mesh(tmp("nan.ply")); }, "non-finite");

  // Face index out of range in an ascii PLY (OpenMesh drops the face: count check).
  write_bytes(tmp("range.ply"),
              "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
              "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
              "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n");
  expect_format_error([] { read_mesh(tmp("range.ply")); }, "faces");
}

// OpenMesh sizes its face buffer from each list length it reads, so a length the file
// cannot hold is refused before OpenMesh runs (one ASCII length of 59 digits made it
// allocate 3 GiB).
TEST(Mesh, ListLengthsBeyondTheFileAreRefused) {
  using gdpnet::mesh::read_mesh;
  const std::string head =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
      "end_header\n0 0 0\n1 0 0\n0 1 0\n";
  // read_mesh of `bytes` must throw a FormatError whose message holds `message`.
  auto refused = [&](const std::string& bytes, const std::string& message) {
    write_bytes(tmp("len.ply"), bytes);
    expect_format_error([] { read_mesh(tmp("len.ply")); }, message);
  };
  // head with its first `what` replaced by `by`
  auto edited = [&](const std::string& what, const std::string& by) {
    std::string h = head;
    return h.replace(h.find(what), what.size(), by);
  };
  write_bytes(tmp("len_ok.ply"), head + "3 0 1 2\n");
  EXPECT_EQ(read_mesh(tmp("len_ok.ply")).F.rows(), 1);
  refused(head + "23011111111111111111111111111111111111111111 0 1 2\n", "bad PLY list length");
  refused(head + "300 0 1 2\n", "for a uchar length");  // more than a uchar holds
  refused(head + "200 0 1 2\n", "runs past the end");
  refused(head, "truncated ASCII PLY");  // the face record is missing
  refused(head + "3 0 1 2-3\n", "bad PLY int value '2-3'");  // operator>> would read "2", then "-3"
  refused(edited("1 0 0", "1 0x 0") + "3 0 1 2\n", "bad PLY float value '0x'");
  refused(edited("end_header", "element junk 1000000000000\nend_header") + "3 0 1 2\n", "no properties");

  // A word left over on a property line, or an element declared twice: OpenMesh's header
  // reader loops on both.
  refused(edited("vertex_indices", "vertex_indices face") + "3 0 1 2\n", "malformed PLY property line");
  refused(edited("end_header", "element vertex 3\nproperty float x\nend_header") + "3 0 1 2\n",
          "declared twice");

  // Binary, little and big endian, with an int length: 2^30 entries in a 100-byte file.
  for (const bool big : {false, true}) {
    std::string b = "ply\nformat binary_" + std::string(big ? "big" : "little") +
                    "_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                    "property float z\nelement face 1\nproperty list int int vertex_indices\n"
                    "end_header\n";
    b += std::string(36, '\0');  // three vertices at the origin
    const char len[4] = {big ? '\x40' : '\0', '\0', '\0', big ? '\0' : '\x40'};
    b += std::string(len, 4) + std::string(12, '\0');
    refused(b, "runs past the end");
    const char neg[4] = {'\xff', '\xff', '\xff', '\xff'};
    refused(b.replace(b.size() - 16, 4, std::string(neg, 4)), "negative PLY list length");
  }
}

TEST(Mesh, NonManifoldRefused) {
  // Three triangles sharing edge (0, 1): OpenMesh would duplicate vertices.
  write_bytes(tmp("nm.obj"),
              "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n");
  expect_format_error([] { gdpnet::mesh::read_mesh(tmp("nm.obj")); }, "duplicate vertices");
}

// The Python module releases the GIL while it writes, so one path may be written from
// several threads at once: each write needs a temporary file of its own (a shared one
// would be truncated under another writer, or renamed away before its own rename).
TEST(Mesh, ConcurrentWritesOfOnePathEachUseTheirOwnTemporaryFile) {
  const Mesh m = grid_mesh();
  const fs::path dir = tmp_dir() / "concurrent";
  fs::create_directories(dir);
  const std::string p = (dir / "same.obj").string();
  const auto errors = gdpnet::testing::write_concurrently(4, 25, [&] { gdpnet::mesh::write_mesh(p, m); });
  for (size_t t = 0; t < errors.size(); ++t) EXPECT_EQ(errors[t], "") << "writer " << t;
  expect_same(m, gdpnet::mesh::read_mesh(p));
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    ++files;
    EXPECT_EQ(e.path().filename().string(), "same.obj") << "left behind";
  }
  EXPECT_EQ(files, 1);
}

TEST(Mesh, ObjSequence) {
  const Mesh m = grid_mesh();
  const int64_t F = 3, N = m.V.rows();
  std::vector<float> frames(size_t(F * N * 3));
  for (size_t i = 0; i < frames.size(); ++i) frames[i] = 0.001f * float(i);
  const std::string dir = tmp("seq");
  const auto paths = gdpnet::mesh::write_obj_sequence(dir, "anim", frames.data(), F, m);
  ASSERT_EQ(paths.size(), 3u);
  for (int64_t f = 0; f < F; ++f) {
    char name[64];
    std::snprintf(name, sizeof name, "anim_%06d.obj", int(f));
    const std::string p = (fs::path(dir) / name).string();
    EXPECT_EQ(paths[size_t(f)], p);
    const Mesh r = gdpnet::mesh::read_mesh(p);
    ASSERT_EQ(r.V.rows(), N);
    EXPECT_TRUE(r.F == m.F);
    EXPECT_EQ(0, std::memcmp(r.V.data(), frames.data() + f * N * 3, sizeof(float) * N * 3));
  }
}
