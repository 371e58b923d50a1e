#include "mesh/obj_loader.h"

#include <tiny_obj_loader.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "mesh/input_error.h"

namespace rad::mesh {

namespace {

// tinyobjloader reads "nan" or an overflowing 1e400 as some finite number
// without complaint, so vertex coordinates are checked here, with strtod.
void check_vertex_numbers(const char* text, const std::string& path, int line) {
  for (int k = 0; k < 3; ++k) {
    char* end = nullptr;
    errno = 0;
    const double value = std::strtod(text, &end);
    if (end == text) throw InputError(path, line, "vertex needs three numeric coordinates");
    if (errno == ERANGE || !representable_coordinate(value))
      throw InputError(path, line, "vertex coordinate is not finite or exceeds 1e12 in magnitude");
    text = end;
  }
}

// tinyobjloader reports no line numbers, so one cheap pass checks every
// vertex statement and records where each face statement is, to name the
// line of whatever is wrong later.
std::vector<int> scan_obj_lines(const std::string& text, const std::string& path) {
  std::vector<int> face_lines;
  std::istringstream in(text);
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    std::size_t i = line.find_first_not_of(" \t");
    if (i == std::string::npos || i + 1 >= line.size()) continue;
    const char c0 = line[i], c1 = line[i + 1];
    if (c1 != ' ' && c1 != '\t') continue;
    if (c0 == 'v') check_vertex_numbers(line.c_str() + i + 2, path, number);
    if (c0 == 'f') face_lines.push_back(number);
  }
  return face_lines;
}

// tinyobjloader reads a colour it cannot parse ('Kd abc', 'Ke nan') as 0:
// the Kd and Ke statements are checked here first, one or three finite
// numbers each, with the line of any other.
void check_mtl_numbers(const std::string& path, const std::string& text) {
  std::istringstream lines(text);
  std::string line;
  for (int number = 1; std::getline(lines, line); ++number) {
    std::istringstream words(line);
    std::string key;
    words >> key;
    if (key != "Kd" && key != "Ke") continue;
    std::vector<std::string> values;
    for (std::string w; words >> w;) values.push_back(w);
    if (values.size() != 1 && values.size() != 3)
      throw InputError(path, number, key + " needs one or three numbers");
    for (const std::string& w : values) {
      char* end = nullptr;
      const double v = std::strtod(w.c_str(), &end);
      if (end == w.c_str() || *end != '\0' || !std::isfinite(v))
        throw InputError(path, number, key + ": '" + w + "' is not a finite number");
    }
  }
}

// Line of the statement `key` after `newmtl name` in an MTL file (or of the
// newmtl itself), for error messages about that material.
int mtl_line(const std::string& mtl_path, const std::string& name, const std::string& key) {
  std::ifstream in(mtl_path);
  std::string line;
  int newmtl_line = 0;
  for (int number = 1; std::getline(in, line); ++number) {
    std::istringstream words(line);
    std::string word;
    words >> word;
    if (word == "newmtl") {
      if (newmtl_line) break;
      std::string n;
      words >> n;
      if (n == name) newmtl_line = number;
    } else if (newmtl_line && word == key) {
      return number;
    }
  }
  return newmtl_line;
}

}  // namespace

Scene load_obj(const std::string& path) {
  const std::string text = read_input_file(path);
  if (text.find_first_not_of(" \t\r\n") == std::string::npos)
    throw InputError(path, "file is empty");
  const std::vector<int> face_lines = scan_obj_lines(text, path);
  const std::string base_dir = std::filesystem::path(path).parent_path().string();

  tinyobj::ObjReaderConfig config;
  config.triangulate = false;
  config.vertex_color = false;
  config.mtl_search_path = base_dir.empty() ? std::string("./") : base_dir + "/";
  tinyobj::ObjReader reader;
  std::istringstream obj_stream(text);
  Scene scene;
  scene.source = path;

  // The material reader is called with the library names found in the OBJ;
  // a missing library is a warning, not an error.
  std::string mtl_file_used;
  struct MaterialReader : tinyobj::MaterialReader {
    std::string dir, obj_path;
    std::string* used;
    std::vector<std::string>* warnings;
    bool operator()(const std::string& name, std::vector<tinyobj::material_t>* materials,
                    std::map<std::string, int>* matMap, std::string* warn,
                    std::string* err) override {
      const std::string full = (dir.empty() ? name : dir + "/" + name);
      std::error_code ec;
      if (std::filesystem::exists(full, ec) && !std::filesystem::is_regular_file(full, ec))
        throw InputError(full, "the material library is not a regular file");
      std::ifstream in(full);
      if (!in) {
        warnings->push_back(obj_path + ": material library '" + full +
                            "' not found; using a default grey, no emission");
        return false;
      }
      *used = full;
      std::ostringstream text;
      text << in.rdbuf();
      check_mtl_numbers(full, text.str());
      std::istringstream mtl(text.str());
      tinyobj::LoadMtl(matMap, materials, &mtl, warn, err);
      return true;
    }
  } material_reader;
  material_reader.dir = base_dir;
  material_reader.obj_path = path;
  material_reader.used = &mtl_file_used;
  material_reader.warnings = &scene.warnings;

  tinyobj::attrib_t attrib;
  std::vector<tinyobj::shape_t> shapes;
  std::vector<tinyobj::material_t> materials;
  std::string warn, err;
  const bool ok = tinyobj::LoadObj(&attrib, &shapes, &materials, &warn, &err, &obj_stream,
                                   &material_reader, /*triangulate=*/false);
  if (!ok) {
    std::string first = err.substr(0, err.find('\n'));
    throw InputError(path,
                     "malformed OBJ: " + (first.empty() ? std::string("parse failure") : first));
  }
  if (!err.empty() && err.find("not found") == std::string::npos) {
    // tinyobjloader reports some malformed statements in err while returning true.
    const std::string first = err.substr(0, err.find('\n'));
    if (first.find("Material") == std::string::npos)
      throw InputError(path, "malformed OBJ: " + first);
  }

  for (const tinyobj::material_t& m : materials) {
    Material material;
    material.name = m.name;
    material.source_file = mtl_file_used;
    material.reflectance = {{m.diffuse[0], m.diffuse[1], m.diffuse[2]}};
    material.emission = {{m.emission[0], m.emission[1], m.emission[2]}};
    bool bad_kd = false, bad_ke = false;
    for (int k = 0; k < 3; ++k) {
      const double rho = material.reflectance[k], e = material.emission[k];
      bad_kd = bad_kd || !std::isfinite(rho) || rho < 0 || rho >= 1;
      bad_ke = bad_ke || !std::isfinite(e) || e < 0;
    }
    material.source_line =
        mtl_line(mtl_file_used, m.name, bad_kd ? "Kd" : (bad_ke ? "Ke" : "newmtl"));
    scene.materials.push_back(material);
  }
  const std::uint32_t default_material = static_cast<std::uint32_t>(scene.materials.size());
  bool default_used = false;

  const std::size_t vertex_count = attrib.vertices.size() / 3;

  std::size_t face_counter = 0;
  for (const tinyobj::shape_t& shape : shapes) {
    std::size_t offset = 0;
    for (std::size_t f = 0; f < shape.mesh.num_face_vertices.size(); ++f, ++face_counter) {
      const int line = face_counter < face_lines.size() ? face_lines[face_counter] : 0;
      const std::size_t count = shape.mesh.num_face_vertices[f];
      Polygon polygon;
      polygon.group = shape.name;
      polygon.source_line = line;
      for (std::size_t k = 0; k < count; ++k) {
        const int index = shape.mesh.indices[offset + k].vertex_index;
        if (index < 0 || static_cast<std::size_t>(index) >= vertex_count) {
          throw InputError(path, line,
                           "face refers to vertex " + std::to_string(index + 1) +
                               ", but the file has " + std::to_string(vertex_count));
        }
        polygon.vertices.push_back({attrib.vertices[3 * index], attrib.vertices[3 * index + 1],
                                    attrib.vertices[3 * index + 2]});
      }
      offset += count;
      const int material_id = f < shape.mesh.material_ids.size() ? shape.mesh.material_ids[f] : -1;
      if (material_id >= 0 && static_cast<std::size_t>(material_id) < materials.size()) {
        polygon.material = static_cast<std::uint32_t>(material_id);
      } else {
        polygon.material = default_material;
        default_used = true;
      }
      scene.polygons.push_back(std::move(polygon));
    }
  }
  if (default_used) scene.materials.push_back({"default", {{0.5, 0.5, 0.5}}, {{0, 0, 0}}, path, 0});
  if (scene.polygons.empty()) throw InputError(path, "no faces in the file");
  return scene;
}

}  // namespace rad::mesh
