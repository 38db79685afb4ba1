// Fuzz target: the safetensors container (gdpnet::st::parse, which st::read_file runs
// on a file's bytes), under every model, checkpoint and MGCN file. Refusal is a
// FormatError; a parsed file must then serialise again.
#include "fuzz_common.h"

#include "gdpnet/model/safetensors.h"

#include <string>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  gdpnet::fuzz::expect_refusal("safetensors", [&] {
    const gdpnet::st::File f = gdpnet::st::parse(bytes, "fuzz input");
    (void)gdpnet::st::serialize(f);
  });
  return 0;
}
