// Reading and writing safetensors files (see gdpnet/safetensors.h).
//
// The reader trusts nothing in the file: every size the header states is checked
// against the real byte count before anything is allocated from it, and the whole
// data section must be covered exactly by the tensors, with no gaps or overlaps.
#include "gdpnet/model/safetensors.h"

#include "gdpnet/common.h"

#include <nlohmann/json.hpp>

#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <utility>

// Tensor bytes are copied with memcpy, which is only correct where the host's float
// layout is the file's (little-endian IEEE 754). The header length is encoded byte by
// byte and does not depend on this.
#if defined(__BYTE_ORDER__) && defined(__ORDER_LITTLE_ENDIAN__) && \
    __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "gdpnet safetensors I/O assumes a little-endian host"
#endif
static_assert(std::numeric_limits<float>::is_iec559 && sizeof(float) == 4,
              "safetensors F32 needs 4-byte IEEE 754 floats");

namespace gdpnet::st {
namespace {

using json = nlohmann::json;

/// Deepest JSON nesting accepted in a header; a valid one needs 3 levels.
constexpr int kMaxJsonDepth = 32;

/// Name of the optional metadata entry of the header.
const char* const kMetadataKey = "__metadata__";

/// Raised from the JSON parser callback (depth limit, duplicate key); turned into a
/// FormatError by the caller.
struct HeaderRejected {
  std::string why;
};

/// Formats a list of integers as "[a, b, c]" for messages.
template <typename T>
std::string list_str(const std::vector<T>& v) {
  std::ostringstream os;
  os << '[';
  for (size_t i = 0; i < v.size(); ++i) os << (i ? ", " : "") << v[i];
  os << ']';
  return os.str();
}

/// Describes a JSON value for messages: its type, and its text when short.
std::string describe(const json& j) {
  std::string text = j.dump(-1, ' ', false, json::error_handler_t::replace);
  if (text.size() > 40) return std::string(j.type_name());
  return std::string(j.type_name()) + " " + text;
}

/// Decodes the 8-byte little-endian header length at `p`.
uint64_t load_u64_le(const char* p) {
  uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(p[i]);
  return v;
}

/// Appends `v` as 8 little-endian bytes to `out`.
void store_u64_le(std::string& out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

/// Multiplies a * b into `out`; false on uint64 overflow.
bool checked_mul(uint64_t a, uint64_t b, uint64_t& out) {
  if (a != 0 && b > std::numeric_limits<uint64_t>::max() / a) return false;
  out = a * b;
  return true;
}

/// Reads a JSON integer that must be a non-negative value fitting in int64.
/// Returns false (and leaves `out`) for floats, other types, negatives or > INT64_MAX.
bool nonneg_int64(const json& j, uint64_t& out) {
  if (j.is_number_unsigned()) {
    const uint64_t v = j.get<uint64_t>();
    if (v > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) return false;
    out = v;
    return true;
  }
  if (j.is_number_integer()) {
    const int64_t v = j.get<int64_t>();
    if (v < 0) return false;
    out = static_cast<uint64_t>(v);
    return true;
  }
  return false;
}

/// A tensor entry of the header after validation, before its bytes are copied.
struct Entry {
  std::string name;
  std::vector<int64_t> shape;
  uint64_t numel = 0;
  uint64_t begin = 0;
  uint64_t end = 0;
};

/// Parses the header text, refusing syntax errors, deep nesting and duplicate keys.
json parse_header_json(const std::string& text, const std::string& what) {
  // One set of seen keys per open object, so that a repeated key (which nlohmann
  // would silently resolve to the last value) is refused at any level.
  std::vector<std::set<std::string>> open_objects;
  json::parser_callback_t cb = [&](int depth, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start:
      case json::parse_event_t::array_start:
        if (depth >= kMaxJsonDepth)
          throw HeaderRejected{"header JSON nests deeper than " + std::to_string(kMaxJsonDepth) +
                               " levels"};
        if (event == json::parse_event_t::object_start) open_objects.emplace_back();
        break;
      case json::parse_event_t::object_end:
        if (!open_objects.empty()) open_objects.pop_back();
        break;
      case json::parse_event_t::key:
        if (!open_objects.empty() && parsed.is_string() &&
            !open_objects.back().insert(parsed.get<std::string>()).second)
          throw HeaderRejected{"header JSON has the duplicate key '" + parsed.get<std::string>() +
                               "'"};
        break;
      default:
        break;
    }
    return true;
  };
  try {
    return json::parse(text, cb, /*allow_exceptions=*/true, /*ignore_comments=*/false);
  } catch (const HeaderRejected& e) {
    throw FormatError(what + ": " + e.why);
  } catch (const json::exception& e) {
    throw FormatError(what + ": header is not valid JSON: " + e.what());
  }
}

/// Checks one tensor entry of the header against the data section of `data_size`
/// bytes: keys, dtype, shape and offsets. Allocates nothing sized by the file.
Entry check_entry(const std::string& name, const json& j, uint64_t data_size,
                  const std::string& what) {
  const std::string where = what + ": tensor '" + name + "': ";
  if (!j.is_object())
    throw FormatError(where + "entry must be an object, found " + describe(j));
  for (const char* key : {"dtype", "shape", "data_offsets"})
    if (!j.contains(key)) throw FormatError(where + "missing key '" + key + "'");
  for (auto it = j.begin(); it != j.end(); ++it)
    if (it.key() != "dtype" && it.key() != "shape" && it.key() != "data_offsets")
      throw FormatError(where + "unexpected key '" + it.key() +
                        "' (expected only dtype, shape, data_offsets)");

  const json& dtype = j.at("dtype");
  if (!dtype.is_string())
    throw FormatError(where + "dtype must be a string, found " + describe(dtype));
  if (dtype.get<std::string>() != "F32")
    throw FormatError(where + "dtype " + dtype.get<std::string>() +
                      " is not supported (expected F32)");

  Entry e;
  e.name = name;
  const json& shape = j.at("shape");
  if (!shape.is_array())
    throw FormatError(where + "shape must be an array of integers, found " + describe(shape));
  // Dims are gathered first (the array is already in memory, so this is bounded by
  // the header size), then multiplied with overflow checks.
  bool has_zero = false;
  for (size_t i = 0; i < shape.size(); ++i) {
    const json& d = shape[i];
    if (d.is_number_integer() && !d.is_number_unsigned() && d.get<int64_t>() < 0)
      throw FormatError(where + "shape[" + std::to_string(i) + "] is " +
                        std::to_string(d.get<int64_t>()) + ", dims must be non-negative");
    uint64_t v = 0;
    if (!nonneg_int64(d, v))
      throw FormatError(where + "shape[" + std::to_string(i) +
                        "] must be an integer in [0, 2^63), found " + describe(d));
    if (v == 0) has_zero = true;
    e.shape.push_back(static_cast<int64_t>(v));
  }
  uint64_t numel = 1;
  if (has_zero) {
    numel = 0;
  } else {
    for (int64_t d : e.shape)
      if (!checked_mul(numel, static_cast<uint64_t>(d), numel))
        throw FormatError(where + "shape " + list_str(e.shape) +
                          " has an element count that overflows 64 bits");
  }
  e.numel = numel;

  const json& offs = j.at("data_offsets");
  if (!offs.is_array() || offs.size() != 2)
    throw FormatError(where + "data_offsets must be an array [begin, end], found " +
                      describe(offs));
  if (!nonneg_int64(offs[0], e.begin) || !nonneg_int64(offs[1], e.end))
    throw FormatError(where + "data_offsets must be non-negative integers, found " +
                      describe(offs));
  const std::string offs_str =
      "data_offsets [" + std::to_string(e.begin) + ", " + std::to_string(e.end) + "]";
  if (e.begin > e.end)
    throw FormatError(where + offs_str + " are out of order (begin > end)");
  if (e.end > data_size)
    throw FormatError(where + offs_str + " lie outside the data section of " +
                      std::to_string(data_size) + " bytes (file truncated?)");
  // Compared by division so that a huge numel cannot wrap around; this also bounds
  // numel by the data section size before anything is allocated from it.
  const uint64_t span = e.end - e.begin;
  if (span % 4 != 0 || span / 4 != numel)
    throw FormatError(where + offs_str + " give " + std::to_string(span) +
                      " bytes but dtype F32 with shape " + list_str(e.shape) + " needs " +
                      (numel > std::numeric_limits<uint64_t>::max() / 4
                           ? std::string("more than 2^64")
                           : std::to_string(numel * 4)));
  return e;
}

/// Reads the "__metadata__" entry: an object whose values are all strings.
std::map<std::string, std::string> check_metadata(const json& j, const std::string& what) {
  const std::string where = what + ": __metadata__ ";
  if (!j.is_object())
    throw FormatError(where + "must be an object of strings, found " + describe(j));
  std::map<std::string, std::string> out;
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (!it.value().is_string())
      throw FormatError(where + "value of key '" + it.key() + "' must be a string, found " +
                        describe(it.value()));
    out.emplace(it.key(), it.value().get<std::string>());
  }
  return out;
}

/// Refuses gaps, overlaps and uncovered trailing bytes: sorted by offset, the tensors
/// must tile [0, data_size) exactly.
void check_coverage(std::vector<const Entry*> order, uint64_t data_size,
                    const std::string& what) {
  std::sort(order.begin(), order.end(), [](const Entry* a, const Entry* b) {
    return a->begin != b->begin ? a->begin < b->begin : a->end < b->end;
  });
  uint64_t cursor = 0;
  const Entry* prev = nullptr;
  auto range = [](const Entry* e) {
    return "'" + e->name + "' [" + std::to_string(e->begin) + ", " + std::to_string(e->end) +
           "]";
  };
  for (const Entry* e : order) {
    if (e->begin < cursor)
      throw FormatError(what + ": tensors " + range(prev) + " and " + range(e) +
                        " overlap in the data section");
    if (e->begin > cursor)
      throw FormatError(what + ": data section bytes [" + std::to_string(cursor) + ", " +
                        std::to_string(e->begin) + ") are not covered by any tensor (gap)");
    cursor = e->end;
    prev = e;  // sorted by begin, so an overlap always involves the previous tensor
  }
  if (cursor != data_size)
    throw FormatError(what + ": data section has " + std::to_string(data_size - cursor) +
                      " trailing bytes [" + std::to_string(cursor) + ", " +
                      std::to_string(data_size) + ") not covered by any tensor");
}

/// Writes all of `bytes` to `f`; false on a write error (errno set).
bool write_all(std::FILE* f, const std::string& bytes) {
  size_t done = 0;
  while (done < bytes.size()) {
    const size_t n = std::fwrite(bytes.data() + done, 1, bytes.size() - done, f);
    if (n == 0) {
      if (errno == 0) errno = EIO;
      return false;
    }
    done += n;
  }
  return true;
}

/// Cleans up after a failed atomic write (closes `f` if open, removes the temporary
/// file `tmp` when `created`, i.e. when it is ours) and throws FormatError naming
/// `path`, the failed step and errno text.
[[noreturn]] void fail_write(const std::string& path, const std::string& tmp,
                             const std::string& step, int err, std::FILE* f, bool created) {
  if (err == 0) err = EIO;
  if (f) std::fclose(f);
  if (created) ::unlink(tmp.c_str());
  throw FormatError(path + ": cannot write (" + step + "): " + std::strerror(err));
}

/// Best-effort fsync of the folder holding `path`, so the rename itself is durable.
/// Failures are ignored: the data is already safe in the renamed file.
void sync_parent_dir(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  (void)::fsync(fd);
  (void)::close(fd);
}

/// Removes the temporary files `NAME.tmp.PID` of earlier writes of `path` whose process
/// is no longer running (a write killed before its rename). Errors are ignored: such
/// files are never read.
void remove_stale_temps(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
  const std::string prefix = (slash == std::string::npos ? path : path.substr(slash + 1)) + ".tmp.";
  DIR* d = ::opendir(dir.c_str());
  if (!d) return;
  std::vector<std::string> stale;
  while (const dirent* e = ::readdir(d)) {
    const std::string name = e->d_name;
    if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) continue;
    // PATH.tmp.PID.TID (temp_path)
    const std::string rest = name.substr(prefix.size());
    const size_t dot = rest.find('.');
    const std::string digits = rest.substr(0, dot);
    const std::string count = dot == std::string::npos ? "" : rest.substr(dot + 1);
    if (digits.empty() || digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos ||
        count.empty() || count.find_first_not_of("0123456789") != std::string::npos)
      continue;
    const pid_t pid = static_cast<pid_t>(std::stol(digits));
    if (pid == ::getpid()) continue;
    if (::kill(pid, 0) != 0 && errno == ESRCH) stale.push_back(dir + "/" + name);
  }
  ::closedir(d);
  for (const std::string& s : stale) (void)::unlink(s.c_str());
}

}  // namespace

File parse(const std::string& bytes, const std::string& what, const ReadLimits& limits) {
  const uint64_t size = bytes.size();
  if (size > limits.max_file_bytes)
    throw FormatError(what + ": file is " + std::to_string(size) + " bytes, above the limit of " +
                      std::to_string(limits.max_file_bytes));
  if (size < 8)
    throw FormatError(what + ": truncated: file is " + std::to_string(size) +
                      " bytes, shorter than the 8-byte header length");
  const uint64_t n = load_u64_le(bytes.data());
  if (n > limits.max_header_bytes)
    throw FormatError(what + ": header length " + std::to_string(n) + " exceeds the limit of " +
                      std::to_string(limits.max_header_bytes) + " bytes");
  if (n > size - 8)
    throw FormatError(what + ": truncated: header length " + std::to_string(n) +
                      " points past the end of the file (only " + std::to_string(size - 8) +
                      " bytes follow the length)");
  const uint64_t data_start = 8 + n;
  const uint64_t data_size = size - data_start;

  const std::string header_text = bytes.substr(8, n);
  // nlohmann stops at a NUL byte and would silently ignore whatever follows it.
  const size_t nul = header_text.find('\0');
  if (nul != std::string::npos)
    throw FormatError(what + ": header is not valid JSON: NUL byte at header offset " +
                      std::to_string(nul));
  const json header = parse_header_json(header_text, what);
  if (!header.is_object())
    throw FormatError(what + ": header must be a JSON object, found " + describe(header));

  File file;
  std::vector<Entry> entries;
  entries.reserve(header.size());
  for (auto it = header.begin(); it != header.end(); ++it) {
    if (it.key() == kMetadataKey)
      file.metadata = check_metadata(it.value(), what);
    else
      entries.push_back(check_entry(it.key(), it.value(), data_size, what));
  }
  std::vector<const Entry*> order;
  order.reserve(entries.size());
  for (const Entry& e : entries) order.push_back(&e);
  check_coverage(order, data_size, what);

  // Every size is now known to fit inside `bytes`: copying cannot over-allocate.
  const char* data = bytes.data() + data_start;
  for (const Entry& e : entries) {
    Tensor t;
    t.shape = e.shape;
    t.data.resize(static_cast<size_t>(e.numel));
    if (e.numel) std::memcpy(t.data.data(), data + e.begin, static_cast<size_t>(e.numel * 4));
    if (limits.require_finite) {
      for (size_t i = 0; i < t.data.size(); ++i) {
        if (!std::isfinite(t.data[i])) {
          const char* kind = std::isnan(t.data[i]) ? "NaN" : (t.data[i] > 0 ? "+Inf" : "-Inf");
          throw FormatError(what + ": tensor '" + e.name + "': non-finite value " + kind +
                            " at flat index " + std::to_string(i));
        }
      }
    }
    file.tensors.emplace(e.name, std::move(t));
  }
  return file;
}

File read_file(const std::string& path, const ReadLimits& limits) {
  struct stat sb {};
  if (::stat(path.c_str(), &sb) != 0)
    throw FormatError(path + ": cannot open: " + std::strerror(errno));
  if (!S_ISREG(sb.st_mode)) throw FormatError(path + ": cannot open: not a regular file");

  std::ifstream in(path, std::ios::binary);
  if (!in) throw FormatError(path + ": cannot open: " + std::strerror(errno));
  in.seekg(0, std::ios::end);
  const std::streamoff end = in.tellg();
  if (!in || end < 0) throw FormatError(path + ": cannot determine the file size");
  const uint64_t size = static_cast<uint64_t>(end);
  if (size > limits.max_file_bytes)
    throw FormatError(path + ": file is " + std::to_string(size) + " bytes, above the limit of " +
                      std::to_string(limits.max_file_bytes));
  in.seekg(0, std::ios::beg);
  std::string bytes(static_cast<size_t>(size), '\0');
  errno = 0;
  if (size && !in.read(&bytes[0], static_cast<std::streamsize>(size)))
    throw FormatError(path + ": read error after " + std::to_string(in.gcount()) + " of " +
                      std::to_string(size) + " bytes" +
                      (errno ? std::string(": ") + std::strerror(errno) : std::string()));
  return parse(bytes, path, limits);
}

std::string serialize(const File& file) {
  json header = json::object();
  uint64_t offset = 0;
  // std::map iterates in name order, so offsets follow the names.
  for (const auto& [name, t] : file.tensors) {
    if (name == kMetadataKey)
      throw InvalidArgument("serialize: tensor name '__metadata__' is reserved");
    uint64_t numel = 1;
    for (int64_t d : t.shape) {
      if (d < 0)
        throw InvalidArgument("serialize: tensor '" + name + "': shape " + list_str(t.shape) +
                              " has a negative dim");
      if (!checked_mul(numel, static_cast<uint64_t>(d), numel))
        throw InvalidArgument("serialize: tensor '" + name + "': shape " + list_str(t.shape) +
                              " has an element count that overflows 64 bits");
    }
    if (numel != t.data.size())
      throw InvalidArgument("serialize: tensor '" + name + "': data has " +
                            std::to_string(t.data.size()) + " values but shape " +
                            list_str(t.shape) + " needs " + std::to_string(numel));
    const uint64_t bytes = numel * 4;  // cannot overflow: numel == data.size()
    header[name] = {{"dtype", "F32"},
                    {"shape", t.shape},
                    {"data_offsets", json::array({offset, offset + bytes})}};
    offset += bytes;
  }
  if (!file.metadata.empty()) header[kMetadataKey] = file.metadata;

  std::string text;
  try {
    text = header.dump();
  } catch (const json::exception& e) {
    throw InvalidArgument(std::string("serialize: a tensor name or metadata string is not "
                                      "valid UTF-8: ") + e.what());
  }
  // Pad so the data section starts at a multiple of 8 bytes (8 + n with n % 8 == 0).
  text.append((8 - text.size() % 8) % 8, ' ');

  std::string out;
  out.reserve(8 + text.size() + static_cast<size_t>(offset));
  store_u64_le(out, text.size());
  out += text;
  for (const auto& kv : file.tensors)
    out.append(reinterpret_cast<const char*>(kv.second.data.data()), kv.second.data.size() * 4);
  return out;
}

std::string temp_path(const std::string& path) {
  return path + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(::syscall(SYS_gettid));
}

void write_bytes_atomic(const std::string& path, const std::string& bytes) {
  const std::string tmp = temp_path(path);
  // O_NOFOLLOW: never write through a symlink planted at the temporary name.
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_NOFOLLOW | O_CLOEXEC, 0666);
  if (fd < 0) fail_write(path, tmp, "create " + tmp, errno, nullptr, false);
  errno = 0;
  std::FILE* f = ::fdopen(fd, "wb");
  if (!f) {
    const int err = errno;
    ::close(fd);
    fail_write(path, tmp, "fdopen", err, nullptr, true);
  }
  errno = 0;
  if (!write_all(f, bytes)) fail_write(path, tmp, "write", errno, f, true);
  errno = 0;
  if (std::fflush(f) != 0) fail_write(path, tmp, "flush", errno, f, true);
  errno = 0;
  if (::fsync(::fileno(f)) != 0) fail_write(path, tmp, "fsync", errno, f, true);
  errno = 0;
  if (std::fclose(f) != 0) fail_write(path, tmp, "close", errno, nullptr, true);
  errno = 0;
  if (std::rename(tmp.c_str(), path.c_str()) != 0)
    fail_write(path, tmp, "rename " + tmp, errno, nullptr, true);
  sync_parent_dir(path);
  remove_stale_temps(path);
}

void write_file(const std::string& path, const File& file) {
  write_bytes_atomic(path, serialize(file));
}

}  // namespace gdpnet::st
