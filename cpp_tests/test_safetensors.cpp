// Tests of the safetensors reader and writer: bit-exact round trips, every refusal
// of a malformed image (with the key word of its message), and atomic writes.
#include "gdpnet/common.h"
#include "gdpnet/model/safetensors.h"

#include <gtest/gtest.h>

#include "concurrent_writes.h"
#include <nlohmann/json.hpp>

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace fs = std::filesystem;
namespace st = gdpnet::st;
using json = nlohmann::json;

namespace {

/// A fresh, uniquely named folder under the GoogleTest temp dir, removed on exit.
struct ScratchDir {
  fs::path path;
  ScratchDir() {
    std::string templ = ::testing::TempDir() + "gdpnet_st_XXXXXX";
    std::vector<char> buf(templ.begin(), templ.end());
    buf.push_back('\0');
    if (!::mkdtemp(buf.data())) throw std::runtime_error("mkdtemp failed");
    path = buf.data();
  }
  ~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  /// Path of `name` inside the folder.
  std::string operator/(const std::string& name) const { return (path / name).string(); }
  /// Names of the entries in the folder, sorted.
  std::vector<std::string> entries() const {
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(path)) out.push_back(e.path().filename().string());
    std::sort(out.begin(), out.end());
    return out;
  }
};

/// Builds a raw image: 8-byte little-endian `length` (header.size() unless given),
/// the header text, then `data`.
std::string image(const std::string& header, const std::string& data = "",
                  std::optional<uint64_t> stated = std::nullopt) {
  const uint64_t length = stated ? *stated : header.size();
  std::string out;
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((length >> (8 * i)) & 0xff));
  return out + header + data;
}

/// `n` float32 values as raw little-endian bytes.
std::string floats(const std::vector<float>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float));
}

/// The bytes of a float, for bit-exact comparison.
uint32_t bits(float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  return u;
}

/// Reads a whole file as bytes.
std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

/// Writes `bytes` to `path` plainly (not atomically), for test fixtures.
void spit(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
}

/// Parses `bytes` expecting a FormatError whose message contains every one of
/// `words`; returns the message (empty if nothing was thrown).
std::string expect_refused(const std::string& bytes, const std::vector<std::string>& words,
                           const st::ReadLimits& limits = {}) {
  std::string msg;
  EXPECT_THROW(
      {
        try {
          st::parse(bytes, "img.safetensors", limits);
        } catch (const gdpnet::FormatError& e) {
          msg = e.what();
          throw;
        }
      },
      gdpnet::FormatError);
  EXPECT_EQ(msg.rfind("img.safetensors: ", 0), 0u) << msg;
  for (const auto& w : words) EXPECT_NE(msg.find(w), std::string::npos) << "'" << w << "' not in: " << msg;
  return msg;
}

/// A small valid file: metadata and two tensors.
st::File sample_file() {
  st::File f;
  f.metadata["format"] = "gdpnet";
  f.metadata["version"] = "1";
  f.tensors["a.w"] = {{2, 3}, {1, 2, 3, 4, 5, 6}};
  f.tensors["b"] = {{4}, {-1, -2, -3, -4}};
  return f;
}

}  // namespace

TEST(Safetensors, RoundTripIsBitIdentical) {
  st::File f;
  f.metadata["format"] = "gdpnet";
  f.metadata["note"] = "ünïcode and \"quotes\"";
  const float denorm = std::numeric_limits<float>::denorm_min();
  f.tensors["special"] = {{2, 4},
                          {0.0f, -0.0f, denorm, -denorm, 1e-40f, std::numeric_limits<float>::max(),
                           std::numeric_limits<float>::lowest(), std::numeric_limits<float>::epsilon()}};
  f.tensors["scalar"] = {{}, {3.25f}};
  f.tensors["empty"] = {{0, 5}, {}};
  f.tensors["z.last"] = {{3}, {1.0f / 3.0f, -7.5f, 123456.789f}};

  const std::string bytes = st::serialize(f);
  const st::File g = st::parse(bytes, "mem");
  EXPECT_EQ(g.metadata, f.metadata);
  ASSERT_EQ(g.tensors.size(), f.tensors.size());
  for (const auto& [name, t] : f.tensors) {
    ASSERT_TRUE(g.tensors.count(name)) << name;
    const st::Tensor& u = g.tensors.at(name);
    EXPECT_EQ(u.shape, t.shape) << name;
    ASSERT_EQ(u.data.size(), t.data.size()) << name;
    for (size_t i = 0; i < t.data.size(); ++i) EXPECT_EQ(bits(u.data[i]), bits(t.data[i])) << name << i;
  }
  EXPECT_TRUE(std::signbit(g.tensors.at("special").data[1]));
  // Serialising again gives the same bytes.
  EXPECT_EQ(st::serialize(g), bytes);
}

TEST(Safetensors, HeaderLayout) {
  const std::string bytes = st::serialize(sample_file());
  uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = (n << 8) | static_cast<unsigned char>(bytes[i]);
  EXPECT_EQ((8 + n) % 8, 0u);
  const std::string text = bytes.substr(8, n);
  EXPECT_EQ(text.front(), '{');
  const size_t last = text.find_last_not_of(' ');
  EXPECT_EQ(text[last], '}');
  const json h = json::parse(text);
  EXPECT_EQ(h["a.w"]["dtype"], "F32");
  EXPECT_EQ(h["a.w"]["shape"], json({2, 3}));
  EXPECT_EQ(h["a.w"]["data_offsets"], json({0, 24}));
  EXPECT_EQ(h["b"]["data_offsets"], json({24, 40}));  // contiguous, in name order
  EXPECT_EQ(h["__metadata__"]["format"], "gdpnet");
  EXPECT_EQ(bytes.size(), 8 + n + 40);
  // Tensors appear in name order in the data section too.
  EXPECT_EQ(bytes.substr(8 + n, 24), floats({1, 2, 3, 4, 5, 6}));
}

TEST(Safetensors, EmptyMetadataIsNotWritten) {
  st::File f;
  f.tensors["x"] = {{1}, {1.0f}};
  const std::string bytes = st::serialize(f);
  EXPECT_EQ(bytes.find("__metadata__"), std::string::npos);
  EXPECT_TRUE(st::parse(bytes, "mem").metadata.empty());
  // A file with nothing at all also round-trips.
  const st::File empty = st::parse(st::serialize(st::File{}), "mem");
  EXPECT_TRUE(empty.tensors.empty());
  EXPECT_TRUE(empty.metadata.empty());
}

TEST(Safetensors, SerializeRefusesInconsistentTensors) {
  st::File f;
  f.tensors["bad"] = {{2, 3}, {1, 2, 3, 4, 5}};
  try {
    st::serialize(f);
    ADD_FAILURE() << "no throw";
  } catch (const gdpnet::InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("'bad'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("needs 6"), std::string::npos) << e.what();
  }
  f.tensors["bad"] = {{-1}, {}};
  EXPECT_THROW(st::serialize(f), gdpnet::InvalidArgument);
  f.tensors.clear();
  f.tensors["__metadata__"] = {{1}, {1.0f}};
  EXPECT_THROW(st::serialize(f), gdpnet::InvalidArgument);
}

TEST(Safetensors, TruncatedImagesAreRefused) {
  const std::string good = st::serialize(sample_file());
  uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = (n << 8) | static_cast<unsigned char>(good[i]);
  ASSERT_NO_THROW(st::parse(good, "mem"));

  // Shorter than the length field.
  for (size_t len : {0, 1, 7}) expect_refused(good.substr(0, len), {"truncated", "8-byte"});
  // Mid-header: the length points past the end.
  for (size_t len : {size_t{8}, size_t{9}, size_t{20}, static_cast<size_t>(8 + n - 1)})
    expect_refused(good.substr(0, len), {"truncated", "header length"});
  // Mid-data: offsets lie outside what is left of the data section.
  for (size_t len : {static_cast<size_t>(8 + n), static_cast<size_t>(8 + n + 3),
                     static_cast<size_t>(8 + n + 24), good.size() - 1})
    expect_refused(good.substr(0, len), {"data_offsets", "outside the data section"});
}

TEST(Safetensors, HeaderLengthIsChecked) {
  const std::string header = R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}})";
  ASSERT_NO_THROW(st::parse(image(header, floats({1})), "mem"));
  // Lying huge: refused before anything is allocated.
  expect_refused(image(header, floats({1}), 1ull << 63), {"header length 9223372036854775808", "limit"});
  expect_refused(image(header, floats({1}), ~0ull), {"header length", "limit"});
  // Within the limit but past the end of the file.
  expect_refused(image(header, floats({1}), 1000), {"header length 1000", "past the end"});
  // A smaller configured limit applies.
  st::ReadLimits small;
  small.max_header_bytes = 16;
  expect_refused(image(header, floats({1})), {"header length", "exceeds the limit of 16"}, small);
  // The file-size limit.
  st::ReadLimits tiny;
  tiny.max_file_bytes = 10;
  expect_refused(image(header, floats({1})), {"above the limit of 10"}, tiny);
}

TEST(Safetensors, InvalidJsonIsRefused) {
  expect_refused(image(""), {"not valid JSON"});
  expect_refused(image(R"({"x": )"), {"not valid JSON"});
  // nlohmann alone would stop at a NUL and ignore the rest.
  expect_refused(image(std::string("{}\0\0", 4)), {"not valid JSON", "NUL byte at header offset 2"});
  expect_refused(image(std::string("{}\0{\"x\":1}", 10)), {"NUL byte"});
  expect_refused(image("[1, 2]"), {"must be a JSON object", "array"});
  expect_refused(image("\"hello\""), {"must be a JSON object", "string"});
  expect_refused(image(std::string(100, '[') + std::string(100, ']')), {"nests deeper"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
                       R"("x":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})",
                       floats({1, 2})),
                 {"duplicate key 'x'"});
  expect_refused(image(R"({"x":{"dtype":"F32","dtype":"F32","shape":[1],"data_offsets":[0,4]}})",
                       floats({1})),
                 {"duplicate key 'dtype'"});
}

TEST(Safetensors, MetadataMustBeStrings) {
  EXPECT_EQ(st::parse(image(R"({"__metadata__":{"k":"v"}})"), "mem").metadata.at("k"), "v");
  expect_refused(image(R"({"__metadata__":[1]})"), {"__metadata__", "must be an object of strings"});
  expect_refused(image(R"({"__metadata__":{"k":1}})"), {"__metadata__", "key 'k'", "must be a string"});
  expect_refused(image(R"({"__metadata__":{"k":null}})"), {"__metadata__", "null"});
}

TEST(Safetensors, TensorEntriesAreChecked) {
  const std::string d4 = floats({1});
  expect_refused(image(R"({"x":[1]})", d4), {"tensor 'x'", "must be an object"});
  expect_refused(image(R"({"x":{"shape":[1],"data_offsets":[0,4]}})", d4), {"tensor 'x'", "missing key 'dtype'"});
  expect_refused(image(R"({"x":{"dtype":"F32","data_offsets":[0,4]}})", d4), {"missing key 'shape'"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1]}})", d4), {"missing key 'data_offsets'"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[0,4],"extra":1}})", d4),
                 {"unexpected key 'extra'"});
  expect_refused(image(R"({"x":{"dtype":32,"shape":[1],"data_offsets":[0,4]}})", d4),
                 {"dtype must be a string", "number 32"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":"1","data_offsets":[0,4]}})", d4),
                 {"shape must be an array"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1.5],"data_offsets":[0,4]}})", d4),
                 {"shape[0] must be an integer", "1.5"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[true],"data_offsets":[0,4]}})", d4),
                 {"shape[0] must be an integer", "boolean"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[0,4,8]}})", d4),
                 {"data_offsets must be an array [begin, end]"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1],"data_offsets":{"a":0}}})", d4),
                 {"data_offsets must be an array [begin, end]"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[-4,0]}})", d4),
                 {"data_offsets must be non-negative integers"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[0.0,4]}})", d4),
                 {"data_offsets must be non-negative integers"});
}

TEST(Safetensors, OnlyF32IsAccepted) {
  for (const char* dt : {"F16", "BF16", "F64", "I32", "U8", "f32"}) {
    const std::string h = std::string(R"({"w":{"dtype":")") + dt + R"(","shape":[2],"data_offsets":[0,8]}})";
    expect_refused(image(h, floats({1, 2})), {"tensor 'w'", std::string("dtype ") + dt, "expected F32"});
  }
}

TEST(Safetensors, ShapesAreChecked) {
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[2,-3],"data_offsets":[0,4]}})", floats({1})),
                 {"shape[1] is -3", "non-negative"});
  // Product overflows 64 bits: must be refused without allocating.
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1000000000000000000,1000000000000000000],)"
                       R"("data_offsets":[0,4]}})",
                       floats({1})),
                 {"overflows 64 bits"});
  // Written as floats, 1e18 is not an integer.
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1e18,1e18],"data_offsets":[0,4]}})", floats({1})),
                 {"shape[0] must be an integer"});
  // Dims above INT64_MAX do not fit the Tensor's int64 shape.
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[18446744073709551615],"data_offsets":[0,4]}})",
                       floats({1})),
                 {"shape[0] must be an integer in [0, 2^63)"});
  // Huge but representable: the size check refuses it before any allocation.
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1000000000,1000000000],"data_offsets":[0,8]}})",
                       floats({1, 2})),
                 {"give 8 bytes", "needs 4000000000000000000"});
  // 2^62 elements: numel * 4 wraps to 0 in 64 bits; must not match offsets [0, 0].
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[4611686018427387904],"data_offsets":[0,0]}})"),
                 {"give 0 bytes", "more than 2^64"});
  // A zero dim makes the tensor empty whatever the other dims are.
  const st::File f =
      st::parse(image(R"({"x":{"dtype":"F32","shape":[1000000000000000000,0],"data_offsets":[0,0]}})"), "mem");
  EXPECT_TRUE(f.tensors.at("x").data.empty());
}

TEST(Safetensors, OffsetsAreChecked) {
  // A tensor whose data_offsets cover fewer bytes than its dtype and shape need: the
  // message names the tensor, both sizes and the offsets.
  try {
    st::parse(image(R"({"dec.w":{"dtype":"F32","shape":[10,20],"data_offsets":[0,400]}})",
                    std::string(400, '\0')),
              "model.safetensors");
    ADD_FAILURE() << "no throw";
  } catch (const gdpnet::FormatError& e) {
    EXPECT_STREQ(e.what(),
                 "model.safetensors: tensor 'dec.w': data_offsets [0, 400] give 400 bytes but dtype "
                 "F32 with shape [10, 20] needs 800");
  }
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[8,4]}})", floats({1, 2})),
                 {"data_offsets [8, 4]", "out of order"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[100,104]}})", floats({1, 2})),
                 {"data_offsets [100, 104]", "outside the data section of 8 bytes"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", floats({1, 2})),
                 {"give 8 bytes", "needs 12"});
  expect_refused(image(R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[0,3]}})", floats({1})),
                 {"give 3 bytes", "needs 4"});
}

TEST(Safetensors, CoverageIsChecked) {
  // Overlap.
  expect_refused(image(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                       R"("b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})",
                       floats({1, 2, 3})),
                 {"'a' [0, 8]", "'b' [4, 12]", "overlap"});
  // Two tensors sharing the same bytes.
  expect_refused(image(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
                       R"("b":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}})",
                       floats({1})),
                 {"overlap"});
  // Gap between tensors.
  expect_refused(image(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
                       R"("b":{"dtype":"F32","shape":[1],"data_offsets":[8,12]}})",
                       floats({1, 2, 3})),
                 {"bytes [4, 8)", "not covered", "gap"});
  // Trailing bytes after the last tensor.
  expect_refused(image(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}})", floats({1}) + "junk!"),
                 {"5 trailing bytes", "[4, 9)", "not covered"});
  // Data but no tensors at all.
  expect_refused(image("{}", "x"), {"1 trailing bytes"});
  // Zero-size tensors at a boundary are fine, in any header order.
  const st::File f = st::parse(image(R"({"z":{"dtype":"F32","shape":[0],"data_offsets":[4,4]},)"
                                     R"("a":{"dtype":"F32","shape":[1],"data_offsets":[4,8]},)"
                                     R"("b":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}})",
                                     floats({1, 2})),
                               "mem");
  EXPECT_EQ(f.tensors.at("a").data, std::vector<float>({2}));
  EXPECT_EQ(f.tensors.at("b").data, std::vector<float>({1}));
  // A zero-size tensor inside another tensor's bytes is an overlap.
  expect_refused(image(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                       R"("z":{"dtype":"F32","shape":[0],"data_offsets":[4,4]}})",
                       floats({1, 2})),
                 {"overlap"});
}

TEST(Safetensors, NonFiniteValuesAreRefused) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  const std::string h = R"({"ok":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
                        R"("w":{"dtype":"F32","shape":[4],"data_offsets":[4,20]}})";
  expect_refused(image(h, floats({0, 1, 2, nan, 4})), {"tensor 'w'", "NaN", "flat index 2"});
  expect_refused(image(h, floats({0, inf, 2, 3, 4})), {"tensor 'w'", "+Inf", "flat index 0"});
  expect_refused(image(h, floats({0, 1, 2, 3, -inf})), {"tensor 'w'", "-Inf", "flat index 3"});
  // Allowed when asked, and kept bit for bit (NaN payload included).
  st::ReadLimits lax;
  lax.require_finite = false;
  uint32_t payload = 0x7fc12345u;
  float odd_nan;
  std::memcpy(&odd_nan, &payload, 4);
  const st::File f = st::parse(image(h, floats({0, odd_nan, inf, -inf, 1})), "mem", lax);
  EXPECT_EQ(bits(f.tensors.at("w").data[0]), payload);
  EXPECT_EQ(f.tensors.at("w").data[1], inf);
  EXPECT_EQ(f.tensors.at("w").data[2], -inf);
}

TEST(Safetensors, ReadFileErrorsNameThePath) {
  ScratchDir dir;
  const std::string missing = dir / "missing.safetensors";
  try {
    st::read_file(missing);
    ADD_FAILURE() << "no throw";
  } catch (const gdpnet::FormatError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind(missing + ": ", 0), 0u) << m;
    EXPECT_NE(m.find(std::strerror(ENOENT)), std::string::npos) << m;
  }
  try {
    st::read_file(dir.path.string());
    ADD_FAILURE() << "no throw";
  } catch (const gdpnet::FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("not a regular file"), std::string::npos) << e.what();
  }
  const std::string shorty = dir / "short.safetensors";
  spit(shorty, "abc");
  try {
    st::read_file(shorty);
    ADD_FAILURE() << "no throw";
  } catch (const gdpnet::FormatError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind(shorty + ": truncated", 0), 0u) << m;
  }
  const std::string big = dir / "big.safetensors";
  spit(big, st::serialize(sample_file()));
  st::ReadLimits tiny;
  tiny.max_file_bytes = 16;
  EXPECT_THROW(st::read_file(big, tiny), gdpnet::FormatError);
  EXPECT_EQ(st::read_file(big).tensors.at("b").data, std::vector<float>({-1, -2, -3, -4}));
}

TEST(Safetensors, WriteFileIsAtomic) {
  ScratchDir dir;
  const std::string path = dir / "model.safetensors";
  st::write_file(path, sample_file());
  st::File second = sample_file();
  second.tensors["b"].data = {9, 8, 7, 6};
  st::write_file(path, second);  // over an existing file
  EXPECT_EQ(st::read_file(path).tensors.at("b").data, std::vector<float>({9, 8, 7, 6}));
  EXPECT_EQ(dir.entries(), std::vector<std::string>({"model.safetensors"}));  // no temp left
  const std::string before = slurp(path);

  // A writer-side refusal touches nothing.
  st::File bad;
  bad.tensors["x"] = {{2}, {1}};
  EXPECT_THROW(st::write_file(path, bad), gdpnet::InvalidArgument);
  EXPECT_EQ(slurp(path), before);

  // The temporary name is blocked (a non-empty folder sits there): creating it fails,
  // the old file stays intact, and the blocker is not ours to remove.
  const std::string blocker = st::temp_path(path);
  fs::create_directory(blocker);
  spit(blocker + "/keep", "x");
  try {
    st::write_file(path, sample_file());
    ADD_FAILURE() << "no throw";
  } catch (const gdpnet::FormatError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind(path + ": cannot write", 0), 0u) << m;
    EXPECT_NE(m.find(std::strerror(EISDIR)), std::string::npos) << m;
  }
  EXPECT_EQ(slurp(path), before);
  EXPECT_TRUE(fs::exists(blocker + "/keep"));
  fs::remove_all(blocker);

  // Target inside a folder that does not exist.
  const std::string nowhere = dir / "no/such/dir/model.safetensors";
  try {
    st::write_bytes_atomic(nowhere, "data");
    ADD_FAILURE() << "no throw";
  } catch (const gdpnet::FormatError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind(nowhere + ": ", 0), 0u) << m;
    EXPECT_NE(m.find(std::strerror(ENOENT)), std::string::npos) << m;
  }
  EXPECT_FALSE(fs::exists(dir / "no"));

  // Target is an existing folder: rename fails; the temp file is removed and the
  // folder stays.
  const std::string folder = dir / "folder";
  fs::create_directory(folder);
  spit(folder + "/inside", "y");
  try {
    st::write_bytes_atomic(folder, "data");
    ADD_FAILURE() << "no throw";
  } catch (const gdpnet::FormatError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind(folder + ": cannot write (rename", 0), 0u) << m;
    EXPECT_NE(m.find(std::strerror(EISDIR)), std::string::npos) << m;
  }
  EXPECT_TRUE(fs::is_directory(folder));
  EXPECT_EQ(slurp(folder + "/inside"), "y");
  EXPECT_EQ(dir.entries(), std::vector<std::string>({"folder", "model.safetensors"}));
  EXPECT_EQ(slurp(path), before);

  // write_bytes_atomic writes exactly the bytes given.
  st::write_bytes_atomic(dir / "raw.bin", std::string("a\0b", 3));
  EXPECT_EQ(slurp(dir / "raw.bin"), std::string("a\0b", 3));
}

TEST(Safetensors, RandomCorruptionNeverCrashes) {
  // Deterministic byte flips and cuts of a valid image: each must either parse or be
  // refused with FormatError, never crash or throw anything else.
  const std::string good = st::serialize(sample_file());
  uint64_t state = 0x9e3779b97f4a7c15ull;
  auto next = [&state]() {
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return state;
  };
  int refused = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    std::string img = good;
    const int flips = 1 + static_cast<int>(next() % 3);
    for (int k = 0; k < flips; ++k) img[next() % img.size()] = static_cast<char>(next() & 0xff);
    if (trial % 5 == 0) img.resize(next() % (img.size() + 1));
    try {
      st::parse(img, "fuzz");
    } catch (const gdpnet::FormatError&) {
      ++refused;
    }
  }
  EXPECT_GT(refused, 0);
}

TEST(Safetensors, ConcurrentWritesOfOnePathEachUseTheirOwnTemporaryFile) {
  // The bindings release the GIL while saving: threads may save one path at once.
  ScratchDir dir;
  const std::string path = dir / "model.safetensors";
  const st::File file = sample_file();
  const auto errors = gdpnet::testing::write_concurrently(4, 25, [&] { st::write_file(path, file); });
  for (size_t t = 0; t < errors.size(); ++t) EXPECT_EQ(errors[t], "") << "writer " << t;
  EXPECT_EQ(st::read_file(path).tensors.size(), file.tensors.size());
  EXPECT_EQ(dir.entries(), std::vector<std::string>({"model.safetensors"}));  // no temp left
}
