// Shared helpers of the fuzz targets (fuzz/*_fuzz.cpp).
//
// Every target hands one input to a reader the product uses and accepts only the
// project's own refusals: gdpnet::FormatError and gdpnet::InvalidArgument. Any other
// exception (std::bad_alloc, a nlohmann::json error, std::out_of_range, ...) is a
// finding: the target prints it and aborts, so libFuzzer records the input as a crash
// and the replay test (fuzz/replay_main.cpp) fails on it.
#pragma once

#include "gdpnet/common.h"

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

namespace gdpnet::fuzz {

/// Runs `read` and swallows the project's refusals; aborts on any other exception.
template <typename Fn>
void expect_refusal(const char* target, Fn&& read) {
  try {
    read();
  } catch (const FormatError&) {
  } catch (const InvalidArgument&) {
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: escaped a non-project exception: %s\n", target, e.what());
    std::abort();
  } catch (...) {
    std::fprintf(stderr, "%s: escaped a non-std exception\n", target);
    std::abort();
  }
}

/// Path of this process's scratch file with extension `ext` (readers that choose
/// the format by extension see it): $GDPNET_FUZZ_TMP, else /dev/shm when writable,
/// else $TMPDIR or /tmp. The name holds the pid, so parallel jobs never share it;
/// the file is removed when the process exits normally.
inline const std::string& scratch_path(const char* ext) {
  static const std::string path = [&] {
    std::string dir;
    if (const char* d = std::getenv("GDPNET_FUZZ_TMP")) dir = d;
    else if (::access("/dev/shm", W_OK) == 0) dir = "/dev/shm";
    else if (const char* t = std::getenv("TMPDIR")) dir = t;
    else dir = "/tmp";
    return dir + "/gdpnet_fuzz_" + std::to_string(::getpid()) + ext;
  }();
  static const bool registered = [] {
    std::atexit([] { ::unlink(path.c_str()); });
    return true;
  }();
  (void)registered;
  return path;
}

/// Writes the input (size bytes) to scratch_path(ext), replacing what was there.
inline const std::string& write_scratch(const uint8_t* data, size_t size, const char* ext) {
  const std::string& path = scratch_path(ext);
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) {
    std::perror(path.c_str());
    std::abort();
  }
  if (size && std::fwrite(data, 1, size, f) != size) {
    std::perror(path.c_str());
    std::abort();
  }
  std::fclose(f);
  return path;
}

}  // namespace gdpnet::fuzz
