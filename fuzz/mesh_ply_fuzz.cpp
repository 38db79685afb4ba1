// Fuzz target: PLY meshes through gdpnet::mesh::read_mesh (the project's header scan,
// then OpenMesh's reader, then the count and index checks).
#include "fuzz_common.h"

#include "gdpnet/io/mesh.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = gdpnet::fuzz::write_scratch(data, size, ".ply");
  gdpnet::fuzz::expect_refusal("mesh_ply", [&] { (void)gdpnet::mesh::read_mesh(path); });
  return 0;
}
