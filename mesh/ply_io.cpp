#include "mesh/ply_io.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <unordered_map>
#include <vector>

#include "mesh/atomic_file.h"
#include "mesh/display.h"
#include "mesh/input_error.h"
#include "parallel/huge_pages.h"
#include "parallel/threading.h"

namespace rad::mesh {

namespace {

// A binary record's fields, one after another.
class RecordWriter {
 public:
  explicit RecordWriter(char* at) : at_(at) {}
  template <class T>
  void put(T value) {
    std::memcpy(at_, &value, sizeof(T));  // little-endian hosts (x86-64, arm64)
    at_ += sizeof(T);
  }

 private:
  char* at_;
};

// Records 0..n-1 of kRecord bytes each, encode(i, writer) filling record
// i: by blocks in parallel, each block written in order (one value at a
// time into the stream, with the colours' sRGB, was office3.mgf's 63 ms
// write on one thread, issue 17).
template <std::size_t kRecord, class Encode>
void write_records(std::ostream& out, std::size_t n, Encode encode) {
  constexpr std::size_t kBlock = std::size_t{1} << 16;
  // Each byte encoded before it is written: not zeroed on one thread first
  // (the Cornell box's 1.3 MB of faces, their pages first touched there,
  // were most of its serial write).
  OverwrittenVector<char> buffer(std::min(n, kBlock) * kRecord);
  for (std::size_t first = 0; first < n; first += kBlock) {
    const std::size_t count = std::min(kBlock, n - first);
    parallel::for_each_index(count, 1024, [&](std::size_t k) {
      RecordWriter w(buffer.data() + k * kRecord);
      encode(first + k, w);
    });
    out.write(buffer.data(), static_cast<std::streamsize>(count * kRecord));
  }
}

}  // namespace

void write_ply(const PatchMesh& mesh, const std::string& path, const ExportOptions& options) {
  AtomicFile file(path);
  std::ofstream& out = file.stream();
  out << "ply\nformat " << (options.ascii ? "ascii" : "binary_little_endian") << " 1.0\n"
      << "comment radiosity engine: vertex radiosity_* = smooth shading (a value per vertex and "
         "side of a discontinuity), face radiosity_* = patch value; linear, scene units\n"
      << "comment exposure " << options.exposure
      << " (red/green/blue = sRGB(clamp(exposure * radiosity)))\n"
      << "element vertex " << mesh.vertex_count() << "\n"
      << "property float x\nproperty float y\nproperty float z\n"
      << "property uchar red\nproperty uchar green\nproperty uchar blue\n"
      << "property float radiosity_r\nproperty float radiosity_g\nproperty float radiosity_b\n"
      << "element face " << mesh.patch_count() << "\n"
      << "property list uchar int vertex_indices\n"
      << "property float radiosity_r\nproperty float radiosity_g\nproperty float radiosity_b\n"
      << "property int surface\nproperty float area\nend_header\n";
  if (!options.ascii) {
    write_records<27>(out, mesh.vertex_count(), [&](std::size_t v, RecordWriter& w) {
      const Vec3 p = mesh.position({static_cast<std::uint32_t>(v)});
      const Rgb b = mesh.vertex_radiosity({static_cast<std::uint32_t>(v)});
      const auto c = display_rgb8(b, options.exposure);
      for (int k = 0; k < 3; ++k) w.put(static_cast<float>(p[k]));
      for (int k = 0; k < 3; ++k) w.put(c[k]);
      for (int k = 0; k < 3; ++k) w.put(static_cast<float>(b[k]));
    });
    write_records<33>(out, mesh.patch_count(), [&](std::size_t f, RecordWriter& w) {
      const PatchId p{static_cast<std::uint32_t>(f)};
      const auto corners = mesh.corners(p);
      const Rgb b = mesh.radiosity(p);
      w.put(std::uint8_t{3});
      for (int k = 0; k < 3; ++k) w.put(static_cast<std::int32_t>(corners[k].index));
      for (int k = 0; k < 3; ++k) w.put(static_cast<float>(b[k]));
      w.put(static_cast<std::int32_t>(mesh.surface(p)));
      w.put(static_cast<float>(mesh.area(p)));
    });
    file.commit();
    return;
  }
  out.precision(9);
  for (std::uint32_t v = 0; v < mesh.vertex_count(); ++v) {
    const Vec3 p = mesh.position({v});
    const Rgb b = mesh.vertex_radiosity({v});
    const auto c = display_rgb8(b, options.exposure);
    out << static_cast<float>(p.x) << ' ' << static_cast<float>(p.y) << ' '
        << static_cast<float>(p.z) << ' ' << int(c[0]) << ' ' << int(c[1]) << ' ' << int(c[2])
        << ' ' << static_cast<float>(b[0]) << ' ' << static_cast<float>(b[1]) << ' '
        << static_cast<float>(b[2]) << '\n';
  }
  for (std::uint32_t f = 0; f < mesh.patch_count(); ++f) {
    const auto corners = mesh.corners({f});
    const Rgb b = mesh.radiosity({f});
    out << "3 " << corners[0].index << ' ' << corners[1].index << ' ' << corners[2].index << ' '
        << static_cast<float>(b[0]) << ' ' << static_cast<float>(b[1]) << ' '
        << static_cast<float>(b[2]) << ' ' << mesh.surface({f}) << ' '
        << static_cast<float>(mesh.area({f})) << '\n';
  }
  file.commit();
}

void write_off(const PatchMesh& mesh, const std::string& path, const ExportOptions& options) {
  AtomicFile file(path);
  std::ofstream& out = file.stream(std::ios::out);
  out.precision(9);
  out << "COFF\n" << mesh.vertex_count() << ' ' << mesh.patch_count() << " 0\n";
  for (std::uint32_t v = 0; v < mesh.vertex_count(); ++v) {
    const Vec3 p = mesh.position({v});
    const auto c = display_rgb8(mesh.vertex_radiosity({v}), options.exposure);
    out << p.x << ' ' << p.y << ' ' << p.z << ' ' << int(c[0]) << ' ' << int(c[1]) << ' '
        << int(c[2]) << " 255\n";
  }
  for (std::uint32_t f = 0; f < mesh.patch_count(); ++f) {
    const auto c = mesh.corners({f});
    out << "3 " << c[0].index << ' ' << c[1].index << ' ' << c[2].index << '\n';
  }
  file.commit();
}

namespace {

enum class PlyType { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

PlyType parse_type(const std::string& name, const std::string& path, int line) {
  static const std::unordered_map<std::string, PlyType> types = {
      {"char", PlyType::Int8},      {"int8", PlyType::Int8},       {"uchar", PlyType::UInt8},
      {"uint8", PlyType::UInt8},    {"short", PlyType::Int16},     {"int16", PlyType::Int16},
      {"ushort", PlyType::UInt16},  {"uint16", PlyType::UInt16},   {"int", PlyType::Int32},
      {"int32", PlyType::Int32},    {"uint", PlyType::UInt32},     {"uint32", PlyType::UInt32},
      {"float", PlyType::Float32},  {"float32", PlyType::Float32}, {"double", PlyType::Float64},
      {"float64", PlyType::Float64}};
  auto it = types.find(name);
  if (it == types.end()) throw InputError(path, line, "unknown PLY property type '" + name + "'");
  return it->second;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::Float32;
  bool is_list = false;
  PlyType count_type = PlyType::UInt8;
};
std::size_t type_bytes(PlyType type) {
  switch (type) {
    case PlyType::Int8:
    case PlyType::UInt8:
      return 1;
    case PlyType::Int16:
    case PlyType::UInt16:
      return 2;
    case PlyType::Int32:
    case PlyType::UInt32:
    case PlyType::Float32:
      return 4;
    case PlyType::Float64:
      return 8;
  }
  return 1;
}

struct PlyElement {
  std::string name;
  std::size_t count = 0;
  std::vector<PlyProperty> properties;
  // The fewest bytes one element takes: a list at least its count; in
  // ASCII a value at least a digit and a separator.
  std::size_t min_bytes(bool ascii) const {
    std::size_t bytes = 0;
    for (const PlyProperty& p : properties)
      bytes += ascii ? 2 : type_bytes(p.is_list ? p.count_type : p.type);
    return std::max<std::size_t>(bytes, 1);
  }
};

// Corners of one PLY face (the engine writes triangles; fans of up to this
// many are read).
constexpr std::size_t kMaxFaceCorners = 1024;

class PlyValueReader {
 public:
  PlyValueReader(std::istream& in, bool ascii, std::string path)
      : in_(in), ascii_(ascii), path_(std::move(path)) {}
  // A list's length: a whole number, at most 2^20 (no polygon has more).
  std::size_t count(PlyType type) {
    const double v = read(type);
    if (!(v >= 0 && v <= 1048576) || v != std::floor(v))
      throw InputError(path_, "PLY list length is negative, fractional or too large");
    return static_cast<std::size_t>(v);
  }
  double read(PlyType type) {
    if (ascii_) {
      double v;
      if (!(in_ >> v)) fail();
      return v;
    }
    switch (type) {
      case PlyType::Int8:
        return get<std::int8_t>();
      case PlyType::UInt8:
        return get<std::uint8_t>();
      case PlyType::Int16:
        return get<std::int16_t>();
      case PlyType::UInt16:
        return get<std::uint16_t>();
      case PlyType::Int32:
        return get<std::int32_t>();
      case PlyType::UInt32:
        return get<std::uint32_t>();
      case PlyType::Float32:
        return get<float>();
      case PlyType::Float64:
        return get<double>();
    }
    return 0;
  }

 private:
  template <class T>
  T get() {
    T v;
    if (!in_.read(reinterpret_cast<char*>(&v), sizeof(T))) fail();
    return v;
  }
  [[noreturn]] void fail() { throw InputError(path_, "PLY data ends early or is malformed"); }
  std::istream& in_;
  bool ascii_;
  std::string path_;
};

}  // namespace

PlyContents read_ply(const std::string& path) {
  require_input_file(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot open file");
  std::string line;
  int line_number = 0;
  auto next_line = [&]() {
    if (!std::getline(in, line)) throw InputError(path, line_number, "PLY header ends early");
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
  };
  next_line();
  if (line != "ply") throw InputError(path, 1, "not a PLY file (no 'ply' magic)");
  bool ascii = false;
  PlyContents contents;
  std::vector<PlyElement> elements;
  while (true) {
    next_line();
    std::istringstream words(line);
    std::string word;
    words >> word;
    if (word == "format") {
      std::string format;
      words >> format;
      if (format == "ascii")
        ascii = true;
      else if (format != "binary_little_endian")
        throw InputError(path, line_number, "unsupported PLY format '" + format + "'");
    } else if (word == "comment") {
      std::string key;
      words >> key;
      if (key == "exposure") words >> contents.exposure;
      // Not a display scale: the default exposure is used instead.
      if (!(contents.exposure > 0) || !std::isfinite(contents.exposure)) contents.exposure = 0;
    } else if (word == "element") {
      PlyElement e;
      long long count = -1;
      words >> e.name >> count;
      if (count < 0) throw InputError(path, line_number, "bad element count");
      e.count = static_cast<std::size_t>(count);
      elements.push_back(e);
    } else if (word == "property") {
      if (elements.empty()) throw InputError(path, line_number, "property before any element");
      PlyProperty p;
      std::string type;
      words >> type;
      if (type == "list") {
        std::string count_type, item_type;
        words >> count_type >> item_type >> p.name;
        p.is_list = true;
        p.count_type = parse_type(count_type, path, line_number);
        p.type = parse_type(item_type, path, line_number);
      } else {
        p.type = parse_type(type, path, line_number);
        words >> p.name;
      }
      elements.back().properties.push_back(p);
    } else if (word == "end_header") {
      break;
    } else if (!word.empty() && word != "obj_info") {
      throw InputError(path, line_number, "unexpected PLY header line '" + word + "'");
    }
  }
  // Counts are checked against what the file holds before anything is
  // allocated (a 58-byte file claiming 10^9 vertices took 8 GB).
  {
    const std::streamoff start = in.tellg();
    in.seekg(0, std::ios::end);
    const auto remaining =
        static_cast<std::size_t>(std::max<std::streamoff>(0, in.tellg() - start));
    in.seekg(start);
    for (const PlyElement& e : elements)
      if (e.count > remaining / e.min_bytes(ascii))
        throw InputError(path, "the header claims " + std::to_string(e.count) + " " + e.name +
                                   " elements, more than the file's " + std::to_string(remaining) +
                                   " bytes of data hold");
  }
  PlyValueReader reader(in, ascii, path);
  PatchMesh& mesh = contents.mesh;
  std::vector<Rgb> vertex_radiosity;
  std::size_t vertex_count = 0;
  for (const PlyElement& e : elements) {
    if (e.name == "vertex") {
      vertex_count = e.count;
      vertex_radiosity.resize(e.count);
      for (std::size_t i = 0; i < e.count; ++i) {
        Vec3 p{};
        Rgb b;
        for (const PlyProperty& prop : e.properties) {
          if (prop.is_list) {
            const auto n = reader.count(prop.count_type);
            for (std::size_t k = 0; k < n; ++k) reader.read(prop.type);
            continue;
          }
          const double v = reader.read(prop.type);
          if (prop.name == "x")
            p.x = v;
          else if (prop.name == "y")
            p.y = v;
          else if (prop.name == "z")
            p.z = v;
          else if (prop.name == "radiosity_r")
            b[0] = v, contents.has_radiosity = true;
          else if (prop.name == "radiosity_g")
            b[1] = v;
          else if (prop.name == "radiosity_b")
            b[2] = v;
        }
        if (!representable_coordinate(p.x) || !representable_coordinate(p.y) ||
            !representable_coordinate(p.z))
          throw InputError(
              path, "vertex " + std::to_string(i) + " is not finite or exceeds 1e12 in magnitude");
        for (int c = 0; c < 3; ++c)
          if (!(b[c] >= 0) || !std::isfinite(b[c]))
            throw InputError(path, "vertex " + std::to_string(i) +
                                       " has a radiosity that is negative or not finite");
        const VertexId id = mesh.add_vertex(p);
        mesh.set_vertex_radiosity(id, b);
        vertex_radiosity[i] = b;
      }
    } else if (e.name == "face") {
      for (std::size_t i = 0; i < e.count; ++i) {
        std::vector<std::uint32_t> indices;
        Rgb b;
        std::uint32_t surface = 0;
        for (const PlyProperty& prop : e.properties) {
          if (prop.is_list) {
            const auto n = reader.count(prop.count_type);
            // The repeat test below is quadratic in the corners.
            if ((prop.name == "vertex_indices" || prop.name == "vertex_index") &&
                n > kMaxFaceCorners)
              throw InputError(path, "face " + std::to_string(i) + " has more than " +
                                         std::to_string(kMaxFaceCorners) + " corners");
            for (std::size_t k = 0; k < n; ++k) {
              const double v = reader.read(prop.type);
              if (prop.name == "vertex_indices" || prop.name == "vertex_index") {
                if (!(v >= 0 && v < static_cast<double>(vertex_count)) || v != std::floor(v))
                  throw InputError(path,
                                   "face " + std::to_string(i) + " refers to a missing vertex");
                if (std::ranges::find(indices, static_cast<std::uint32_t>(v)) != indices.end())
                  throw InputError(path, "face " + std::to_string(i) + " repeats a vertex");
                indices.push_back(static_cast<std::uint32_t>(v));
              }
            }
            continue;
          }
          const double v = reader.read(prop.type);
          if (prop.name == "radiosity_r")
            b[0] = v;
          else if (prop.name == "radiosity_g")
            b[1] = v;
          else if (prop.name == "radiosity_b")
            b[2] = v;
          else if (prop.name == "surface") {
            // Checked before the cast (undefined beyond the type's range).
            if (!(v >= 0 && v < 2147483648.0) || v != std::floor(v))
              throw InputError(path, "face " + std::to_string(i) +
                                         " has a surface that is not a whole number below 2^31");
            surface = static_cast<std::uint32_t>(v);
          }
        }
        for (int c = 0; c < 3; ++c)
          if (!(b[c] >= 0) || !std::isfinite(b[c]))
            throw InputError(path, "face " + std::to_string(i) +
                                       " has a radiosity that is negative or not finite");
        // Fans for polygons with more than three corners.
        for (std::size_t k = 1; k + 1 < indices.size(); ++k) {
          const PatchId patch =
              mesh.add_patch({indices[0]}, {indices[k]}, {indices[k + 1]}, {surface, {}, {}});
          mesh.set_radiosity(patch, b);
        }
      }
    } else {
      for (std::size_t i = 0; i < e.count; ++i)
        for (const PlyProperty& prop : e.properties) {
          const std::size_t n = prop.is_list ? reader.count(prop.count_type) : 1;
          for (std::size_t k = 0; k < n; ++k) reader.read(prop.type);
        }
    }
  }
  if (mesh.patch_count() == 0) throw InputError(path, "PLY file has no faces");
  return contents;
}

}  // namespace rad::mesh
