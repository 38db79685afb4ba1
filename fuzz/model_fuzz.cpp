// Fuzz target: the model file, read by gdpnet::Model::load (what gdpnet._native.Model.load
// runs): safetensors, then the metadata (format, version, config JSON, identities) and
// every tensor's shape against the config.
#include "fuzz_common.h"

#include "gdpnet/model/model.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = gdpnet::fuzz::write_scratch(data, size, ".gdpnet");
  gdpnet::fuzz::expect_refusal("model", [&] { (void)gdpnet::Model::load(path); });
  return 0;
}
