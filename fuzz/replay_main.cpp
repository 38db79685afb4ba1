// Standalone driver for the fuzz targets in builds without libFuzzer (GCC): runs
// LLVMFuzzerTestOneInput once on every file named on the command line, and on every
// file below every folder named there (in sorted path order). A crash, sanitizer
// report or abort of the target ends the process with a failure; otherwise it prints
// how many inputs it replayed and exits 0.
//
//   fuzz_replay_<target> fuzz/corpus/<target> fuzz/regressions/<target> [FILE...]
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <system_error>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

namespace fs = std::filesystem;

bool read_bytes(const fs::path& p, std::vector<uint8_t>& out) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return false;
  out.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return !in.bad();
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<fs::path> files;
  for (int i = 1; i < argc; ++i) {
    const fs::path p(argv[i]);
    std::error_code ec;
    if (fs::is_directory(p, ec)) {
      for (const auto& e : fs::recursive_directory_iterator(p, ec))
        if (e.is_regular_file(ec)) files.push_back(e.path());
    } else if (fs::is_regular_file(p, ec)) {
      files.push_back(p);
    } else {
      // A missing folder is an empty set (e.g. no regressions yet for a target).
      std::fprintf(stderr, "replay: skipping %s (not a file or folder)\n", argv[i]);
    }
  }
  std::sort(files.begin(), files.end());
  std::vector<uint8_t> bytes;
  for (const fs::path& p : files) {
    if (!read_bytes(p, bytes)) {
      std::fprintf(stderr, "replay: cannot read %s\n", p.c_str());
      return 2;
    }
    if (std::getenv("GDPNET_REPLAY_VERBOSE")) std::fprintf(stderr, "replay: %s\n", p.c_str());
    LLVMFuzzerTestOneInput(bytes.data(), bytes.size());
  }
  std::printf("replayed %zu inputs\n", files.size());
  return 0;
}
