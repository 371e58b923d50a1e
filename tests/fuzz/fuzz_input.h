// What the fuzz targets share: a private folder per process and the
// input's parts written into it as files. An input is one or more parts
// separated by a line "---" (an OBJ, then its MTL; an MGF, then a file it
// may include), so that one mutated input can exercise a pair of files.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include "mesh/input_error.h"
#include "mesh/mesher.h"
#include "mesh/scene.h"

namespace rad::fuzz {

// The folder, made once and emptied by each call of write_parts.
inline const std::string& folder() {
  static const std::string path = [] {
    const auto p = std::filesystem::temp_directory_path() /
                   ("radiosity_fuzz_" + std::to_string(static_cast<long>(getpid())));
    std::filesystem::create_directories(p);
    return p.string();
  }();
  return path;
}

// Splits the input at "\n---\n" and writes the parts to `names` in the
// folder (parts beyond the names are dropped; missing ones are not
// written). Returns the paths of all the names.
inline std::vector<std::string> write_parts(const std::uint8_t* data, std::size_t size,
                                            const std::vector<std::string>& names) {
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(folder(), ec))
    std::filesystem::remove_all(entry.path(), ec);
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> paths;
  std::size_t from = 0;
  for (std::size_t k = 0; k < names.size(); ++k) {
    paths.push_back(folder() + "/" + names[k]);
    if (from > text.size()) continue;
    const std::size_t end = std::min(text.find("\n---\n", from), text.size());
    std::ofstream(paths.back(), std::ios::binary).write(text.data() + from, end - from);
    from = end + 5;
  }
  return paths;
}

// Loads a scene file and, when small, meshes it: bad input must end in
// InputError, and meshing is where hostile geometry hangs or crashes
// (slivers, far coordinates, duplicates); a bounded mesh keeps runs short.
inline void load_and_mesh(const std::string& path) {
  try {
    const mesh::Scene scene = mesh::load_scene(path);
    if (scene.polygons.size() <= 64) mesh::mesh_scene(scene, {.max_patches = 20000});
  } catch (const InputError&) {
  }
}

}  // namespace rad::fuzz
