// Fuzz target: the training checkpoint, read by gdpnet::Trainer::resume (what
// gdpnet._native.Trainer.resume runs): safetensors, both configs, identities, the
// training state JSON, parameters and both Adam moments.
#include "fuzz_common.h"

#include "gdpnet/model/trainer.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = gdpnet::fuzz::write_scratch(data, size, ".ckpt");
  gdpnet::fuzz::expect_refusal("checkpoint", [&] { (void)gdpnet::Trainer::resume(path); });
  return 0;
}
