// Fuzz target: a PLY as `radiosity render` reads it (ASCII or binary).
#include "fuzz_input.h"
#include "mesh/input_error.h"
#include "mesh/ply_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto paths = rad::fuzz::write_parts(data, size, {"s.ply"});
  try {
    rad::mesh::read_ply(paths[0]);
  } catch (const rad::InputError&) {
  }
  return 0;
}
