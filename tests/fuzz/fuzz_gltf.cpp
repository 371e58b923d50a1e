// Fuzz target: a glTF scene (JSON or GLB: the loader goes by the first
// bytes) and an external buffer "s.bin" as the second part, loaded,
// validated and, when small, meshed. Anything but an InputError is a finding.
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  rad::fuzz::load_and_mesh(rad::fuzz::write_parts(data, size, {"s.gltf", "s.bin"})[0]);
  return 0;
}
