// Fuzz target: the MGCN file, read by gdpnet::MGCN::load (gdpnet._native.MGCN.load):
// safetensors, config JSON, the mesh hierarchy (faces, kept vertices, up-sampling
// indices and weights) and the parameters.
#include "fuzz_common.h"

#include "gdpnet/mgcn/mgcn.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = gdpnet::fuzz::write_scratch(data, size, ".mgcn");
  gdpnet::fuzz::expect_refusal("mgcn", [&] { (void)gdpnet::MGCN::load(path); });
  return 0;
}
