// Fuzz target: an OBJ scene and its MTL ("mtllib m.mtl" reaches the second
// part), loaded, validated and, when small, meshed. Anything but an
// InputError (a signal, a sanitizer report, another exception) is a finding.
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  rad::fuzz::load_and_mesh(rad::fuzz::write_parts(data, size, {"s.obj", "m.mtl"})[0]);
  return 0;
}
