// Fuzz target: a points file (`reference --points`) and a reference CSV
// (`bench`), the same text read both ways.
#include "fuzz_input.h"
#include "mesh/input_error.h"
#include "radiosity/reference.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto paths = rad::fuzz::write_parts(data, size, {"p.txt"});
  try {
    rad::read_points(paths[0]);
  } catch (const rad::InputError&) {
  }
  try {
    rad::read_reference_csv(paths[0]);
  } catch (const rad::InputError&) {
  }
  return 0;
}
