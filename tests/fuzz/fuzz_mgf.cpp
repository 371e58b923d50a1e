// Fuzz target: an MGF scene and a second file it may include ("i i.mgf"),
// loaded, validated and, when small, meshed (see fuzz_obj.cpp).
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  rad::fuzz::load_and_mesh(rad::fuzz::write_parts(data, size, {"s.mgf", "i.mgf"})[0]);
  return 0;
}
