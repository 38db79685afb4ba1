// Fuzz target: the JSON configs stored in model, checkpoint and MGCN files (and given to
// ModelConfig.from_json / MGCNConfig.from_json): every input is read as a ModelConfig,
// a TrainConfig and an MGCNConfig; an accepted config must serialise again.
#include "fuzz_common.h"

#include "gdpnet/mgcn/mgcn.h"
#include "gdpnet/model/model.h"

#include <string>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  gdpnet::fuzz::expect_refusal("config_json", [&] {
    (void)gdpnet::model_config_to_json(gdpnet::model_config_from_json(text, "fuzz ModelConfig"));
  });
  gdpnet::fuzz::expect_refusal("config_json", [&] {
    (void)gdpnet::train_config_to_json(gdpnet::train_config_from_json(text, "fuzz TrainConfig"));
  });
  gdpnet::fuzz::expect_refusal("config_json", [&] {
    (void)gdpnet::MGCNConfig::from_json(text, "fuzz MGCNConfig").to_json();
  });
  return 0;
}
