// Mesh and animation file I/O; see gdpnet/mesh.h for the contract.

// OpenMesh's property containers (PropertyT<Vec2f>::push_back) trip GCC's
// -Wmaybe-uninitialized inside libstdc++ at -O1 and above: a false positive in
// third-party code, silenced for this translation unit only.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#include "gdpnet/io/mesh.h"

#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/PolyMesh_ArrayKernelT.hh>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>
#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

namespace gdpnet::mesh {
namespace {

using OMesh = OpenMesh::PolyMesh_ArrayKernelT<>;
namespace fs = std::filesystem;

[[noreturn]] void fail_read(const std::string& path, const std::string& what) {
  throw FormatError("read_mesh: " + path + ": " + what);
}

std::string lower_ext(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

std::vector<std::string> split_ws(const std::string& line) {
  std::vector<std::string> out;
  std::istringstream is(line);
  std::string tok;
  while (is >> tok) out.push_back(tok);
  return out;
}

// ---------------------------------------------------------------- PLY header scan

int ply_type_size(const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "int32" || t == "uint32" || t == "float" ||
      t == "float32")
    return 4;
  if (t == "double" || t == "float64") return 8;
  return -1;
}

bool ply_is_float(const std::string& t) {
  return t == "float" || t == "float32" || t == "double" || t == "float64";
}

bool ply_is_signed_int(const std::string& t) {
  return t == "char" || t == "int8" || t == "short" || t == "int16" || t == "int" || t == "int32";
}

// One property of a PLY element: a scalar of `item` type, or a list whose length has
// `count` type and whose entries have `item` type.
struct PlyProperty {
  bool list = false;
  std::string count;  // list length type ("uchar", "int", ...); empty for a scalar
  std::string item;   // scalar or list entry type
};

struct PlyElement {
  std::string name;
  int64_t count = 0;
  std::vector<PlyProperty> props;
};

struct PlyScan {
  bool binary = false;
  bool big_endian = false;
  int64_t n_vertices = -1;
  int64_t n_faces = 0;
  std::vector<PlyElement> elements;
};

PlyScan scan_ply(const std::string& path, std::istream& in) {
  PlyScan s;
  std::string line;
  int line_no = 0;
  bool ended = false;
  bool have_format = false;
  int64_t bytes = 0;
  while (std::getline(in, line)) {
    bytes += int64_t(line.size()) + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line_no == 1) {
      if (line != "ply") fail_read(path, "not a PLY file (first line is not 'ply')");
      continue;
    }
    if (bytes > (1 << 20)) fail_read(path, "PLY header longer than 1 MiB");
    if (line.find('\0') != std::string::npos)
      fail_read(path, "PLY header line " + std::to_string(line_no) + " contains a NUL byte");
    std::vector<std::string> t = split_ws(line);
    if (t.empty() || t[0] == "comment" || t[0] == "obj_info") continue;
    if (t[0] == "end_header") {
      ended = true;
      break;
    }
    if (t[0] == "format") {
      if (t.size() != 3) fail_read(path, "malformed PLY format line '" + line + "' (expected 'format TYPE 1.0')");
      // PLY has one version; OpenMesh's reader loops on a version it cannot parse.
      if (t[2] != "1.0") fail_read(path, "unsupported PLY version '" + t[2] + "' (only 1.0 exists)");
      if (t[1] == "ascii") {
        s.binary = false;
      } else if (t[1] == "binary_little_endian" || t[1] == "binary_big_endian") {
        s.binary = true;
        s.big_endian = t[1] == "binary_big_endian";
      } else {
        fail_read(path, "unknown PLY format '" + t[1] + "'");
      }
      have_format = true;
    } else if (t[0] == "element") {
      if (t.size() != 3) fail_read(path, "malformed PLY element line '" + line + "'");
      PlyElement e;
      e.name = t[1];
      char* end = nullptr;
      errno = 0;
      long long c = std::strtoll(t[2].c_str(), &end, 10);
      if (errno != 0 || end == t[2].c_str() || end != t[2].c_str() + t[2].size() || c < 0)
        fail_read(path, "bad PLY element count '" + t[2] + "'");
      e.count = c;
      for (const PlyElement& prev : s.elements)
        if (prev.name == e.name) fail_read(path, "PLY element '" + e.name + "' declared twice");
      if (e.name == "vertex") s.n_vertices = c;
      if (e.name == "face") s.n_faces = c;
      s.elements.push_back(e);
    } else if (t[0] == "property") {
      if (s.elements.empty()) fail_read(path, "PLY property before any element");
      PlyElement& e = s.elements.back();
      // Exactly 3 or 5 tokens: OpenMesh reads the header token by token, so a word left over
      // on a property line would be read as the next keyword (its reader then loops).
      if (t.size() == 5 && t[1] == "list") {
        if (ply_type_size(t[2]) < 0 || ply_type_size(t[3]) < 0)
          fail_read(path, "unknown PLY list type in '" + line + "'");
        if (ply_is_float(t[2]))
          fail_read(path, "PLY list length type must be an integer type in '" + line + "'");
        e.props.push_back({true, t[2], t[3]});
      } else if (t.size() == 3) {
        if (ply_type_size(t[1]) < 0) fail_read(path, "unknown PLY property type '" + t[1] + "'");
        e.props.push_back({false, "", t[1]});
      } else {
        fail_read(path, "malformed PLY property line '" + line + "'");
      }
    } else {
      fail_read(path, "unexpected PLY header line '" + line + "'");
    }
  }
  if (!ended) fail_read(path, "PLY header has no end_header");
  if (!have_format) fail_read(path, "PLY header has no format line");
  if (s.n_vertices < 0) fail_read(path, "PLY header declares no vertex element");
  for (const PlyElement& e : s.elements)
    if (e.count > 0 && e.props.empty())
      fail_read(path, "PLY element '" + e.name + "' has " + std::to_string(e.count) +
                          " records but no properties");
  return s;
}

// Largest length a list length of type `t` can hold.
int64_t ply_count_max(const std::string& t) {
  if (t == "char" || t == "int8") return 127;
  if (t == "uchar" || t == "uint8") return 255;
  if (t == "short" || t == "int16") return 32767;
  if (t == "ushort" || t == "uint16") return 65535;
  if (t == "int" || t == "int32") return 2147483647LL;
  return 4294967295LL;  // uint, uint32
}

// Walks every record of the PLY body (everything after end_header) and checks that each
// list length is a valid integer of its type and that the entries it announces are in the
// file, so that OpenMesh, which sizes its buffers from these lengths, never allocates more
// than the file holds. Time and memory are linear in the file size.
void walk_ply_body(const std::string& path, const PlyScan& s, const std::string& body) {
  const bool big_endian = s.big_endian;
  size_t pos = 0;
  const size_t n = body.size();
  auto where = [](const PlyElement& e, int64_t r) {
    return " (element '" + e.name + "', record " + std::to_string(r) + ")";
  };
  if (s.binary) {
    for (const PlyElement& e : s.elements) {
      bool has_list = false;
      int64_t fixed = 0;
      for (const PlyProperty& p : e.props) {
        if (p.list) has_list = true;
        else fixed += ply_type_size(p.item);
      }
      if (!has_list) {  // fixed-size records: skip them at once
        if (fixed > 0 && e.count > int64_t(n - pos) / fixed)
          fail_read(path, "truncated binary PLY: element '" + e.name + "' needs " +
                              std::to_string(e.count) + " records of " + std::to_string(fixed) +
                              " bytes");
        pos += size_t(e.count * fixed);
        continue;
      }
      for (int64_t r = 0; r < e.count; ++r) {
        for (const PlyProperty& p : e.props) {
          if (!p.list) {
            const size_t sz = size_t(ply_type_size(p.item));
            if (n - pos < sz) fail_read(path, "truncated binary PLY" + where(e, r));
            pos += sz;
            continue;
          }
          const size_t cs = size_t(ply_type_size(p.count));
          if (n - pos < cs) fail_read(path, "truncated binary PLY" + where(e, r));
          uint64_t raw = 0;
          for (size_t k = 0; k < cs; ++k) {
            const uint64_t b = static_cast<unsigned char>(body[pos + k]);
            raw |= big_endian ? b << (8 * (cs - 1 - k)) : b << (8 * k);
          }
          pos += cs;
          const int64_t len = int64_t(raw);
          if (ply_is_signed_int(p.count) && ((raw >> (8 * cs - 1)) & 1u))
            fail_read(path, "negative PLY list length" + where(e, r));
          const int64_t is = ply_type_size(p.item);
          if (len > int64_t(n - pos) / is)
            fail_read(path, "truncated binary PLY: a list of " + std::to_string(len) +
                                " entries runs past the end of the file" + where(e, r));
          pos += size_t(len * is);
        }
      }
    }
    return;
  }
  auto next_token = [&](const PlyElement& e, int64_t r) {
    while (pos < n && std::isspace(static_cast<unsigned char>(body[pos]))) ++pos;
    if (pos >= n) fail_read(path, "truncated ASCII PLY: the file ends" + where(e, r));
    const size_t b = pos;
    while (pos < n && !std::isspace(static_cast<unsigned char>(body[pos]))) ++pos;
    return std::string(body, b, pos - b);
  };
  // Every value must be one whole number: OpenMesh reads them with operator>>, which stops
  // inside a token such as "3-3" and takes its rest ("-3") as the next list length.
  auto check_value = [&](const std::string& tok, const std::string& type, const PlyElement& e,
                         int64_t r) {
    const bool integer = !ply_is_float(type);
    char* end = nullptr;
    errno = 0;
    if (integer) (void)std::strtoll(tok.c_str(), &end, 10);
    else (void)std::strtod(tok.c_str(), &end);
    if (end == tok.c_str() || *end != '\0' || (integer && errno != 0))
      fail_read(path, "bad PLY " + type + " value '" + tok.substr(0, 40) + "'" + where(e, r));
  };
  for (const PlyElement& e : s.elements) {
    for (int64_t r = 0; r < e.count; ++r) {
      for (const PlyProperty& p : e.props) {
        const std::string tok = next_token(e, r);
        if (!p.list) {
          check_value(tok, p.item, e, r);
          continue;
        }
        char* end = nullptr;
        errno = 0;
        const long long len = std::strtoll(tok.c_str(), &end, 10);
        if (errno != 0 || end == tok.c_str() || *end != '\0' || len < 0 ||
            len > ply_count_max(p.count))
          fail_read(path, "bad PLY list length '" + tok.substr(0, 40) + "' for a " + p.count +
                              " length" + where(e, r));
        // Each entry is a token of at least one byte and a separator.
        if (len > int64_t(n - pos + 1) / 2)
          fail_read(path, "PLY list of " + std::to_string(len) + " entries runs past the end "
                          "of the file" + where(e, r));
        for (long long k = 0; k < len; ++k) check_value(next_token(e, r), p.item, e, r);
      }
    }
  }
}

// ---------------------------------------------------------------- OBJ scan

struct ObjScan {
  int64_t n_vertices = 0;
  int64_t n_faces = 0;
};

ObjScan scan_obj(const std::string& path, std::istream& in) {
  ObjScan s;
  std::string line;
  int64_t line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::vector<std::string> t = split_ws(line);
    if (t.empty()) continue;
    const std::string where = " (line " + std::to_string(line_no) + ")";
    if (t[0] == "v") {
      if (t.size() < 4) fail_read(path, "vertex with fewer than 3 coordinates" + where);
      for (int k = 1; k <= 3; ++k) {
        char* end = nullptr;
        float x = std::strtof(t[k].c_str(), &end);
        if (end == t[k].c_str() || *end != '\0')
          fail_read(path, "bad vertex coordinate '" + t[k] + "'" + where);
        if (!std::isfinite(x))
          fail_read(path, "non-finite vertex coordinate '" + t[k] + "'" + where);
      }
      ++s.n_vertices;
    } else if (t[0] == "f") {
      if (t.size() < 4) fail_read(path, "face with fewer than 3 vertices" + where);
      std::vector<int64_t> ids;
      for (size_t k = 1; k < t.size(); ++k) {
        std::string num = t[k].substr(0, t[k].find('/'));
        char* end = nullptr;
        errno = 0;
        long long v = std::strtoll(num.c_str(), &end, 10);
        if (num.empty() || *end != '\0' || errno != 0 || v == 0)
          fail_read(path, "bad face index '" + t[k] + "'" + where);
        int64_t idx = v > 0 ? v - 1 : s.n_vertices + v;
        if (idx < 0 || idx >= s.n_vertices)
          fail_read(path, "face index " + num + " out of range (" +
                              std::to_string(s.n_vertices) + " vertices defined before it)" +
                              where);
        if (std::find(ids.begin(), ids.end(), idx) != ids.end())
          fail_read(path, "face with a repeated vertex" + where);
        ids.push_back(idx);
      }
      ++s.n_faces;
    }
  }
  return s;
}

}  // namespace

// ---------------------------------------------------------------- read_mesh

Mesh read_mesh(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) fail_read(path, "file not found");
  if (fs::is_directory(path, ec)) fail_read(path, "is a directory");
  const std::string ext = lower_ext(path);
  if (ext != ".ply" && ext != ".obj")
    fail_read(path, "unsupported extension '" + ext + "' (expected .ply or .obj)");
  const auto file_size = int64_t(fs::file_size(path, ec));
  if (ec) fail_read(path, "cannot stat file: " + ec.message());
  if (file_size == 0) fail_read(path, "empty file");

  int64_t want_v = 0, want_f = 0;
  {
    std::ifstream in(path, std::ios::binary);
    if (!in) fail_read(path, "cannot open file");
    if (ext == ".ply") {
      PlyScan s = scan_ply(path, in);
      const std::string body{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
      walk_ply_body(path, s, body);
      want_v = s.n_vertices;
      want_f = s.n_faces;
    } else {
      ObjScan s = scan_obj(path, in);
      want_v = s.n_vertices;
      want_f = s.n_faces;
    }
  }
  if (want_v == 0) fail_read(path, "no vertices");

  OMesh om;
  OpenMesh::IO::Options opt;
  bool ok = false;
  try {
    ok = OpenMesh::IO::read_mesh(om, path, opt);
  } catch (const std::exception& e) {
    fail_read(path, std::string("OpenMesh failed: ") + e.what());
  }
  if (!ok) fail_read(path, "unreadable or corrupt file (OpenMesh could not read it)");
  if (int64_t(om.n_vertices()) != want_v)
    fail_read(path, "file declares " + std::to_string(want_v) + " vertices but OpenMesh built " +
                        std::to_string(om.n_vertices()) +
                        " (non-manifold faces make OpenMesh duplicate vertices; refused so that "
                        "vertex order stays that of the file)");
  if (int64_t(om.n_faces()) != want_f)
    fail_read(path, "file declares " + std::to_string(want_f) + " faces but OpenMesh kept " +
                        std::to_string(om.n_faces()) +
                        " (a face has an index out of range, a repeated vertex or fewer than 3 "
                        "vertices)");

  Mesh m;
  m.V.resize(Eigen::Index(want_v), 3);
  for (const auto vh : om.vertices()) {
    const auto& p = om.point(vh);
    for (int k = 0; k < 3; ++k) {
      if (!std::isfinite(p[k]))
        fail_read(path, "non-finite coordinate at vertex " + std::to_string(vh.idx()));
      m.V(vh.idx(), k) = p[k];
    }
  }
  int64_t n_tri = 0;
  for (const auto fh : om.faces()) n_tri += int64_t(om.valence(fh)) - 2;
  m.F.resize(Eigen::Index(n_tri), 3);
  Eigen::Index row = 0;
  std::vector<int32_t> poly;
  for (const auto fh : om.faces()) {
    poly.clear();
    for (auto fv = om.cfv_ccwiter(fh); fv.is_valid(); ++fv) poly.push_back(fv->idx());
    if (poly.size() < 3) fail_read(path, "face with fewer than 3 vertices");
    for (size_t k = 1; k + 1 < poly.size(); ++k) {
      m.F(row, 0) = poly[0];
      m.F(row, 1) = poly[k];
      m.F(row, 2) = poly[k + 1];
      ++row;
    }
  }
  return m;
}

// ---------------------------------------------------------------- writing

namespace {

void check_mesh(const Mesh& m, const char* who) {
  const std::string w(who);
  require(m.V.cols() == 3, w + ": V must be #V by 3");
  require(m.F.cols() == 3 || m.F.rows() == 0, w + ": F must be #F by 3");
  require(m.V.rows() <= std::numeric_limits<int32_t>::max(), w + ": too many vertices");
  for (Eigen::Index i = 0; i < m.F.rows(); ++i)
    for (Eigen::Index k = 0; k < m.F.cols(); ++k)
      require(m.F(i, k) >= 0 && m.F(i, k) < m.V.rows(),
              w + ": face " + std::to_string(i) + " has index " + std::to_string(m.F(i, k)) +
                  " out of range [0, " + std::to_string(m.V.rows()) + ")");
}

// A name no other write of this process uses: writers on several threads (the Python
// module releases the GIL) each draw their own number.
std::string temp_name(const std::string& path, const std::string& ext) {
  static std::atomic<unsigned> counter{0};
  fs::path p(path);
  std::string stem = p.stem().string();
  fs::path tmp = p.parent_path() / ("." + stem + ".tmp" + std::to_string(::getpid()) + "_" +
                                    std::to_string(counter.fetch_add(1)) + ext);
  return tmp.string();
}

/// Removes, from `dir`, the temporary files (temp_name, extension `ext`) whose stem
/// satisfies `ours` and whose process is no longer running: writes killed before their
/// rename. Errors are ignored (such files are never read).
template <class Pred>
void remove_stale_temps(const fs::path& dir, const std::string& ext, Pred ours) {
  std::error_code ec;
  std::vector<fs::path> stale;
  for (fs::directory_iterator it(dir.empty() ? fs::path(".") : dir, ec), end; !ec && it != end;
       it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() <= 1 + ext.size() || name[0] != '.' ||
        name.compare(name.size() - ext.size(), ext.size(), ext) != 0)
      continue;
    const std::string body = name.substr(1, name.size() - 1 - ext.size());  // STEM.tmpPID_K
    const size_t at = body.rfind(".tmp");
    if (at == std::string::npos || !ours(body.substr(0, at))) continue;
    const std::string mid = body.substr(at + 4);
    const size_t us = mid.find('_');
    if (us == 0 || us == std::string::npos || us > 9 || us + 1 == mid.size() ||
        mid.find_first_not_of("0123456789_") != std::string::npos)
      continue;
    const pid_t pid = static_cast<pid_t>(std::stol(mid.substr(0, us)));
    if (pid != ::getpid() && ::kill(pid, 0) != 0 && errno == ESRCH) stale.push_back(it->path());
  }
  for (const fs::path& f : stale) fs::remove(f, ec);
}

/// fsyncs `tmp` and renames it over `path`; FormatError naming `path` and the cause.
void commit(const std::string& tmp, const std::string& path, const char* who) {
  const int fd = ::open(tmp.c_str(), O_RDONLY | O_CLOEXEC);
  const int err = fd < 0 ? errno : (::fsync(fd) != 0 ? errno : 0);
  if (fd >= 0) ::close(fd);
  std::error_code ec;
  if (err != 0) {
    fs::remove(tmp, ec);
    throw FormatError(std::string(who) + ": " + path + ": cannot write: " + std::strerror(err));
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    const std::string reason = ec.message();
    fs::remove(tmp, ec);
    throw FormatError(std::string(who) + ": " + path + ": cannot rename temporary file: " + reason);
  }
}

/// Removes the stale temporary files of writes of `path` (remove_stale_temps).
void remove_stale_temps_of(const std::string& path) {
  const fs::path p(path);
  const std::string stem = p.stem().string();
  remove_stale_temps(p.parent_path(), p.extension().string(),
                     [&](const std::string& s) { return s == stem; });
}

// Writes rows of `V` (n by 3 floats, row-major) and faces of F to an OBJ file.
void write_obj_file(const std::string& path, const float* V, int64_t n, const MatR<int32_t>& F,
                    const char* who) {
  const std::string tmp = temp_name(path, ".obj");
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f)
    throw FormatError(std::string(who) + ": " + path + ": cannot open for writing: " +
                      std::strerror(errno));
  errno = 0;
  bool ok = std::fprintf(f, "# gdpnet\n") > 0;
  for (int64_t i = 0; i < n && ok; ++i)
    ok = std::fprintf(f, "v %.9g %.9g %.9g\n", double(V[3 * i]), double(V[3 * i + 1]),
                      double(V[3 * i + 2])) > 0;
  for (Eigen::Index i = 0; i < F.rows() && ok; ++i)
    ok = std::fprintf(f, "f %d %d %d\n", F(i, 0) + 1, F(i, 1) + 1, F(i, 2) + 1) > 0;
  int err = ok ? 0 : errno;
  if (std::fclose(f) != 0 && ok) {
    ok = false;
    err = errno;
  }
  if (!ok) {
    std::remove(tmp.c_str());
    throw FormatError(std::string(who) + ": " + path + ": cannot write: " +
                      std::strerror(err != 0 ? err : EIO));
  }
  commit(tmp, path, who);
}

}  // namespace

void write_mesh(const std::string& path, const Mesh& mesh) {
  check_mesh(mesh, "write_mesh");
  const std::string ext = lower_ext(path);
  if (ext == ".obj") {
    write_obj_file(path, mesh.V.data(), mesh.V.rows(), mesh.F, "write_mesh");
    remove_stale_temps_of(path);
    return;
  }
  if (ext != ".ply")
    throw FormatError("write_mesh: " + path + ": unsupported extension '" + ext +
                      "' (expected .ply or .obj)");
  OMesh om;
  om.reserve(size_t(mesh.V.rows()), size_t(3 * mesh.F.rows()), size_t(mesh.F.rows()));
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i)
    om.add_vertex(OMesh::Point(mesh.V(i, 0), mesh.V(i, 1), mesh.V(i, 2)));
  std::vector<OMesh::VertexHandle> vh(3);
  for (Eigen::Index i = 0; i < mesh.F.rows(); ++i) {
    for (int k = 0; k < 3; ++k) vh[size_t(k)] = OMesh::VertexHandle(mesh.F(i, k));
    require(vh[0] != vh[1] && vh[1] != vh[2] && vh[0] != vh[2],
            "write_mesh: face " + std::to_string(i) + " is degenerate (repeated vertex)");
    require(om.add_face(vh).is_valid(),
            "write_mesh: face " + std::to_string(i) +
                " is non-manifold (OpenMesh refuses it; write .obj instead)");
  }
  // OpenMesh writes into memory: its file writer does not report a failed write (a full
  // disk gave a truncated file), so the bytes go to disk here with every step checked.
  OpenMesh::IO::Options opt(OpenMesh::IO::Options::Binary | OpenMesh::IO::Options::LSB);
  std::ostringstream buf(std::ios::out | std::ios::binary);
  bool ok = false;
  try {
    ok = OpenMesh::IO::write_mesh(om, buf, ".ply", opt);
  } catch (const std::exception&) {
    ok = false;
  }
  if (!ok || !buf) throw FormatError("write_mesh: " + path + ": OpenMesh could not write the mesh");
  const std::string bytes = buf.str();
  const std::string tmp = temp_name(path, ".ply");
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f)
    throw FormatError("write_mesh: " + path + ": cannot open for writing: " + std::strerror(errno));
  errno = 0;
  ok = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  int err = ok ? 0 : errno;
  if (std::fclose(f) != 0 && ok) {
    ok = false;
    err = errno;
  }
  if (!ok) {
    std::remove(tmp.c_str());
    throw FormatError("write_mesh: " + path + ": cannot write: " + std::strerror(err != 0 ? err : EIO));
  }
  commit(tmp, path, "write_mesh");
  remove_stale_temps_of(path);
}

std::vector<std::string> write_obj_sequence(const std::string& dir, const std::string& prefix,
                                            const float* frames, int64_t n_frames,
                                            const Mesh& topology) {
  check_mesh(topology, "write_obj_sequence");
  require(n_frames >= 0, "write_obj_sequence: negative frame count");
  require(frames != nullptr || n_frames == 0, "write_obj_sequence: frames is null");
  const int64_t n = topology.V.rows();
  for (int64_t i = 0; i < n_frames * n * 3; ++i)
    require(std::isfinite(frames[i]), "write_obj_sequence: non-finite value in frame " +
                                          std::to_string(i / (n * 3)));
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw FormatError("write_obj_sequence: " + dir + ": cannot create folder");
  std::vector<std::string> paths;
  for (int64_t f = 0; f < n_frames; ++f) {
    char num[32];
    std::snprintf(num, sizeof num, "_%06lld.obj", static_cast<long long>(f));
    const std::string p = (fs::path(dir) / (prefix + num)).string();
    write_obj_file(p, frames + f * n * 3, n, topology.F, "write_obj_sequence");
    paths.push_back(p);
  }
  // One scan for the whole sequence: temporary files of PREFIX_NNNNNN.obj left by a kill.
  const std::string head = prefix + "_";
  remove_stale_temps(fs::path(dir), ".obj", [&](const std::string& s) {
    return s.size() > head.size() && s.compare(0, head.size(), head) == 0 &&
           s.find_first_not_of("0123456789", head.size()) == std::string::npos;
  });
  return paths;
}

}  // namespace gdpnet::mesh
