#include "mesh/mgf_loader.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <set>
#include <sstream>

#include "mesh/input_error.h"

namespace rad::mesh {

namespace {

constexpr double kPi = std::numbers::pi;

// Row-major 4x4 affine transform.
struct Transform {
  std::array<double, 12> m{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
  Vec3 apply(Vec3 p) const {
    return {m[0] * p.x + m[1] * p.y + m[2] * p.z + m[3],
            m[4] * p.x + m[5] * p.y + m[6] * p.z + m[7],
            m[8] * p.x + m[9] * p.y + m[10] * p.z + m[11]};
  }
  Vec3 apply_vector(Vec3 v) const {
    return {m[0] * v.x + m[1] * v.y + m[2] * v.z, m[4] * v.x + m[5] * v.y + m[6] * v.z,
            m[8] * v.x + m[9] * v.y + m[10] * v.z};
  }
  // this then `after`: after * this
  Transform then(const Transform& a) const {
    Transform r;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 4; ++j) {
        double s = j == 3 ? a.m[4 * i + 3] : 0.0;
        for (int k = 0; k < 3; ++k) s += a.m[4 * i + k] * m[4 * k + j];
        r.m[4 * i + j] = s;
      }
    }
    return r;
  }
  double determinant() const {
    return m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) +
           m[2] * (m[4] * m[9] - m[5] * m[8]);
  }
};

Transform rotation(int axis, double degrees) {
  const double a = degrees * kPi / 180, c = std::cos(a), s = std::sin(a);
  Transform t;
  const int i = (axis + 1) % 3, j = (axis + 2) % 3;
  t.m[4 * i + i] = c;
  t.m[4 * i + j] = -s;
  t.m[4 * j + i] = s;
  t.m[4 * j + j] = c;
  return t;
}

// Linear sRGB of a chromaticity with Y = 1, relative to the equal-energy
// white (x = y = 1/3), which MGF scenes use as their white.
Rgb xy_to_rgb(double x, double y) {
  auto raw = [](double x, double y) {
    const double X = x / y, Y = 1, Z = (1 - x - y) / y;
    return Rgb{{3.2406 * X - 1.5372 * Y - 0.4986 * Z, -0.9689 * X + 1.8758 * Y + 0.0415 * Z,
                0.0557 * X - 0.2040 * Y + 1.0570 * Z}};
  };
  const Rgb c = raw(x, y), white = raw(1.0 / 3, 1.0 / 3);
  Rgb out{{std::max(0.0, c[0] / white[0]), std::max(0.0, c[1] / white[1]),
           std::max(0.0, c[2] / white[2])}};
  const double lum = out.luminance();
  return lum > 0 ? out * (1 / lum) : Rgb{{1, 1, 1}};
}

// Planckian locus chromaticity (Kim et al. 2002 cubic fits), 1667-25000 K.
Rgb cct_to_rgb(double t) {
  t = std::clamp(t, 1667.0, 25000.0);
  const double x =
      t <= 4000 ? -0.2661239e9 / (t * t * t) - 0.2343589e6 / (t * t) + 0.8776956e3 / t + 0.179910
                : -3.0258469e9 / (t * t * t) + 2.1070379e6 / (t * t) + 0.2226347e3 / t + 0.240390;
  const double y =
      t <= 2222   ? -1.1063814 * x * x * x - 1.34811020 * x * x + 2.18555832 * x - 0.20219683
      : t <= 4000 ? -0.9549476 * x * x * x - 1.37418593 * x * x + 2.09137015 * x - 0.16748867
                  : 3.0817580 * x * x * x - 5.87338670 * x * x + 3.75112997 * x - 0.37001483;
  return xy_to_rgb(x, y);
}

struct Colour {
  Rgb rgb{{1, 1, 1}};  // luminance 1
};

struct MgfMaterial {
  double rd = 0, ed = 0;
  Rgb rd_colour{{1, 1, 1}}, ed_colour{{1, 1, 1}};
  int sides = 2;
  bool specular = false;
};

struct Vertex {
  Vec3 p, n;
};

class MgfReader {
 public:
  explicit MgfReader(Scene& scene) : scene_(scene) { materials_[""] = {}; }

  void read_file(const std::string& path, const Transform& base, int depth) {
    if (depth > 32) throw InputError(path, "includes nested more than 32 deep (a cycle?)");
    const int saved_depth = depth_;
    depth_ = depth;
    require_input_file(path);
    std::ifstream in(path);
    if (!in) throw InputError(path, "cannot open file");
    std::vector<std::pair<int, std::vector<std::string>>> lines;
    std::string line, pending;
    int first_line = 0;
    for (int number = 1; std::getline(in, line); ++number) {
      if (!line.empty() && line.back() == '\r') line.pop_back();
      if (pending.empty()) first_line = number;
      if (!line.empty() && line.back() == '\\') {
        pending += line.substr(0, line.size() - 1) + " ";
        continue;
      }
      pending += line;
      const auto hash = pending.find('#');
      if (hash != std::string::npos) pending.resize(hash);
      std::istringstream words(pending);
      std::vector<std::string> w;
      for (std::string s; words >> s;) w.push_back(s);
      if (!w.empty()) lines.push_back({first_line, std::move(w)});
      pending.clear();
    }
    process(path, lines, 0, lines.size(), base);
    depth_ = saved_depth;
  }

  void finish() {
    shift_back_copies(scene_, back_copies_);
    if (!ignored_.empty()) {
      std::string list;
      for (const std::string& s : ignored_) list += (list.empty() ? "" : ", ") + s;
      scene_.warnings.push_back(scene_.source + ": MGF entities ignored (" + list + ")");
    }
    if (specular_warned_)
      scene_.warnings.push_back(scene_.source +
                                ": specular and transmitted parts ignored (diffuse solver)");
    if (!degenerate_cxy_.empty())
      scene_.warnings.push_back(degenerate_cxy_ +
                                ": cxy with y = 0 (no luminance) read as y = 0.01");
    if (cspec_warned_)
      scene_.warnings.push_back(scene_.source +
                                ": cspec colours approximated by three band averages");
  }

 private:
  using Lines = std::vector<std::pair<int, std::vector<std::string>>>;

  [[noreturn]] void fail(const std::string& file, int line, const std::string& message) const {
    throw InputError(file, line, message);
  }

  // A coordinate (or translation) w[i]: beyond kMaxCoordinate (geometry.h) single-precision rays
  // lose the scene, and products of such values overflow.
  double coordinate(const std::string& file, int line, const std::vector<std::string>& w,
                    std::size_t i) const {
    if (i >= w.size()) fail(file, line, "missing a number");
    const double v = number(file, line, w[i]);
    if (!representable_coordinate(v)) fail(file, line, "coordinate " + w[i] + " beyond 1e12");
    return v;
  }

  double number(const std::string& file, int line, const std::string& s) const {
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (end == s.c_str() || *end != '\0' || !std::isfinite(v))
      fail(file, line, "'" + s + "' is not a number");
    return v;
  }

  // xf arguments from position `start`: the transforms, with -a N arrays
  // expanded into all their copies.
  std::vector<Transform> parse_xf(const std::string& file, int line,
                                  const std::vector<std::string>& w, std::size_t start) {
    std::vector<Transform> result = {Transform{}};
    Transform current;
    int array = 0;
    auto flush = [&]() {
      std::vector<Transform> next;
      const int copies = array > 0 ? array : 1;
      // -a counts multiply, within one xf and with the arrays around it (a
      // block inside an array runs once per copy): a few of them ask for
      // more copies than memory or time holds.
      if (copies_in_force_ * result.size() * static_cast<std::size_t>(copies) > kMaxCopies)
        fail(file, line, "xf arrays make more than " + std::to_string(kMaxCopies) + " copies");
      for (const Transform& r : result) {
        Transform step;  // current^k
        for (int k = 0; k < copies; ++k) {
          next.push_back(r.then(step));
          step = step.then(current);
        }
        if (array == 0) {
          next.back() = r.then(current);
        }
      }
      result = next;
      current = Transform{};
      array = 0;
    };
    for (std::size_t k = start; k < w.size(); ++k) {
      const std::string& op = w[k];
      auto arg = [&](std::size_t i) {
        if (k + i >= w.size()) fail(file, line, "xf option " + op + " needs an argument");
        return number(file, line, w[k + i]);
      };
      Transform t;
      if (op == "-t") {
        t.m[3] = coordinate(file, line, w, k + 1), t.m[7] = coordinate(file, line, w, k + 2),
        t.m[11] = coordinate(file, line, w, k + 3);
        k += 3;
      } else if (op == "-rx" || op == "-ry" || op == "-rz") {
        t = rotation(op[2] - 'x', arg(1));
        k += 1;
      } else if (op == "-s") {
        const double s = arg(1);
        if (!(std::fabs(s) >= 1e-6 && std::fabs(s) <= 1e6))
          fail(file, line, "xf scale must be between 1e-6 and 1e6 in magnitude");
        for (int i = 0; i < 3; ++i) t.m[5 * i] = s;
        k += 1;
      } else if (op == "-mx" || op == "-my" || op == "-mz") {
        t.m[5 * (op[2] - 'x')] = -1;
      } else if (op == "-a") {
        flush();
        const double count = arg(1);  // checked before the cast (UB beyond int)
        if (!(count >= 1 && count <= 10000))
          fail(file, line, "xf array count must be between 1 and 10000");
        array = static_cast<int>(count);
        k += 1;
        continue;
      } else if (op == "-i") {
        k += 1;  // instance name: ignored
        continue;
      } else {
        fail(file, line, "unknown xf option '" + op + "'");
      }
      current = current.then(t);
    }
    flush();
    return result;
  }

  // Processes lines [begin, end) under transform `xf`.
  void process(const std::string& file, const Lines& lines, std::size_t begin, std::size_t end,
               const Transform& xf) {
    for (std::size_t k = begin; k < end; ++k) {
      const int line = lines[k].first;
      const std::vector<std::string>& w = lines[k].second;
      const std::string& e = w[0];
      // Arrays and includes repeat statements: the total is bounded, so that a
      // small hostile file cannot ask for years of work.
      if (++statements_ > kMaxStatements)
        fail(file, line,
             "the file's arrays and includes expand to more than " +
                 std::to_string(kMaxStatements) + " statements");
      if (e == "xf") {
        if (w.size() == 1) fail(file, line, "xf end without a matching xf");
        // The block runs to the matching bare xf, or to the end of the file.
        int depth = 1;
        std::size_t j = k + 1;
        for (; j < end; ++j) {
          const auto& ww = lines[j].second;
          if (ww[0] == "xf") depth += ww.size() == 1 ? -1 : 1;
          if (depth == 0) break;
        }
        if (++nesting_ > kMaxNesting)
          fail(file, line, "xf blocks nested more than " + std::to_string(kMaxNesting) + " deep");
        const std::vector<Transform> copies = parse_xf(file, line, w, 1);
        const std::size_t outer = copies_in_force_;
        copies_in_force_ *= copies.size();
        for (const Transform& t : copies) process(file, lines, k + 1, j, t.then(xf));
        copies_in_force_ = outer;
        --nesting_;
        k = j;
      } else if (e == "i") {
        if (w.size() < 2) fail(file, line, "include needs a file name");
        const std::filesystem::path included = std::filesystem::path(file).parent_path() / w[1];
        const std::vector<Transform> copies = parse_xf(file, line, w, 2);
        const std::size_t outer = copies_in_force_;
        copies_in_force_ *= copies.size();
        for (const Transform& t : copies) read_file(included.string(), t.then(xf), depth_ + 1);
        copies_in_force_ = outer;
      } else if (e == "o") {
        if (w.size() > 1)
          objects_.push_back(w[1]);
        else if (!objects_.empty())
          objects_.pop_back();
      } else if (e == "v") {
        if (w.size() < 2) fail(file, line, "vertex needs a name");
        current_vertex_ = w[1];
        if (w.size() >= 4 && w[2] == "=")
          vertices_[w[1]] = vertices_.count(w[3]) ? vertices_[w[3]] : Vertex{};
        else
          vertices_[w[1]];
      } else if (e == "p" || e == "n") {
        if (w.size() != 4) fail(file, line, e + " needs three numbers");
        const Vec3 v{coordinate(file, line, w, 1), coordinate(file, line, w, 2),
                     coordinate(file, line, w, 3)};
        (e == "p" ? vertices_[current_vertex_].p : vertices_[current_vertex_].n) = v;
      } else if (e == "m") {
        if (w.size() >= 3 && w[2] == "=") {
          materials_[w[1]] =
              w.size() >= 4 && materials_.count(w[3]) ? materials_[w[3]] : MgfMaterial{};
          material_ = w[1];
        } else if (w.size() >= 2) {
          if (!materials_.count(w[1])) fail(file, line, "material '" + w[1] + "' is not defined");
          material_ = w[1];
        } else {
          material_ = "";
        }
        material_index_.erase(material_);
      } else if (e == "c") {
        if (w.size() >= 3 && w[2] == "=") {
          colours_[w[1]] = w.size() >= 4 && colours_.count(w[3]) ? colours_[w[3]] : Colour{};
          colour_ = w[1];
        } else if (w.size() >= 2) {
          if (!colours_.count(w[1])) fail(file, line, "colour '" + w[1] + "' is not defined");
          colour_ = w[1];
        } else {
          colour_ = "";
          colours_[""] = Colour{};
        }
      } else if (e == "cxy") {
        if (w.size() != 3) fail(file, line, "cxy needs x and y");
        const double x = number(file, line, w[1]);
        double y = number(file, line, w[2]);
        if (!(x >= 0 && y >= 0 && x + y <= 1))
          fail(file, line, "cxy outside the chromaticity triangle");
        // y = 0 has no luminance to scale (some RenderPark scenes use it for
        // saturated colours): moved just inside the triangle, with a warning.
        if (y < 0.01) {
          y = 0.01;
          degenerate_cxy_ = file_and_line(file, line);
        }
        colours_[colour_].rgb = xy_to_rgb(x, y);
      } else if (e == "cct") {
        if (w.size() != 2) fail(file, line, "cct needs a temperature");
        const double kelvin = number(file, line, w[1]);
        if (!(kelvin > 0)) fail(file, line, "cct needs a positive temperature (kelvin)");
        colours_[colour_].rgb = cct_to_rgb(kelvin);
      } else if (e == "cspec") {
        if (w.size() < 4) fail(file, line, "cspec needs a range and samples");
        const double l0 = number(file, line, w[1]), l1 = number(file, line, w[2]);
        const std::size_t n = w.size() - 3;
        double band[3] = {0, 0, 0};
        int count[3] = {0, 0, 0};
        for (std::size_t s = 0; s < n; ++s) {
          const double lambda = n > 1 ? l0 + (l1 - l0) * s / (n - 1) : l0;
          const int b = lambda < 500 ? 2 : (lambda < 600 ? 1 : 0);
          band[b] += number(file, line, w[3 + s]);
          ++count[b];
        }
        Rgb c;
        for (int b = 0; b < 3; ++b) c[b] = count[b] ? band[b] / count[b] : 0;
        const double lum = c.luminance();
        colours_[colour_].rgb = lum > 0 ? c * (1 / lum) : Rgb{{1, 1, 1}};
        cspec_warned_ = true;
      } else if (e == "cmix") {
        Rgb mix;
        double total = 0;
        for (std::size_t s = 1; s + 1 < w.size(); s += 2) {
          const double weight = number(file, line, w[s]);
          if (!colours_.count(w[s + 1]))
            fail(file, line, "colour '" + w[s + 1] + "' is not defined");
          mix = mix + colours_[w[s + 1]].rgb * weight;
          total += weight;
        }
        const double lum = mix.luminance();
        colours_[colour_].rgb = lum > 0 ? mix * (1 / lum) : Rgb{{1, 1, 1}};
        (void)total;
      } else if (e == "rd" || e == "ed") {
        if (w.size() != 2) fail(file, line, e + " needs one number");
        MgfMaterial& m = materials_[material_];
        (e == "rd" ? m.rd : m.ed) = number(file, line, w[1]);
        (e == "rd" ? m.rd_colour : m.ed_colour) = colours_[colour_].rgb;
        material_index_.erase(material_);
        if (e == "rd") material_lines_[material_] = {file, line};
      } else if (e == "rs" || e == "ts" || e == "td") {
        specular_warned_ = true;
      } else if (e == "sides") {
        const double sides = w.size() == 2 ? number(file, line, w[1]) : 0;
        if (sides != 1 && sides != 2) fail(file, line, "sides needs 1 or 2");
        materials_[material_].sides = static_cast<int>(sides);
        material_index_.erase(material_);
      } else if (e == "ir") {
        // Index of refraction: no meaning for a diffuse solver.
      } else if (e == "f") {
        std::vector<Vec3> poly;
        for (std::size_t s = 1; s < w.size(); ++s)
          poly.push_back(xf.apply(vertex(file, line, w[s]).p));
        if (poly.size() < 3) fail(file, line, "face needs at least three vertices");
        add_polygon(std::move(poly), file, line, xf);
      } else if (e == "sph" || e == "cyl" || e == "cone" || e == "ring" || e == "torus" ||
                 e == "prism") {
        tessellate(file, line, w, xf);
      } else {
        ignored_.insert(e);
      }
    }
  }

  const Vertex& vertex(const std::string& file, int line, const std::string& name) {
    auto it = vertices_.find(name);
    if (it == vertices_.end()) fail(file, line, "vertex '" + name + "' is not defined");
    return it->second;
  }

  std::uint32_t current_material(const std::string& file, int line) {
    auto it = material_index_.find(material_);
    if (it != material_index_.end()) return it->second;
    const MgfMaterial& m = materials_[material_];
    Material out;
    out.name = material_.empty() ? "default" : material_;
    out.reflectance = m.rd_colour * m.rd;
    out.emission = m.ed_colour * m.ed;
    // Colour conversion can push a channel of a bright material past 1:
    // scale it back, keeping the hue.
    if (out.reflectance.max() >= 0.99 && m.rd < 0.99)
      out.reflectance = out.reflectance * (0.99 / out.reflectance.max());
    const auto where =
        material_lines_.count(material_) ? material_lines_[material_] : std::pair{file, line};
    out.source_file = where.first;
    out.source_line = where.second;
    scene_.materials.push_back(out);
    const auto index = static_cast<std::uint32_t>(scene_.materials.size() - 1);
    material_index_[material_] = index;
    return index;
  }

  void add_polygon(std::vector<Vec3> poly, const std::string& file, int line, const Transform& xf) {
    // A mirroring transform reverses the winding.
    if (xf.determinant() < 0) std::reverse(poly.begin(), poly.end());
    const std::uint32_t material = current_material(file, line);
    // Arrays multiply the faces: bound what a small file can make (each
    // polygon takes about 200 bytes here and a few kB meshed).
    if (scene_.polygons.size() >= kMaxScenePolygons)
      fail(file, line,
           "the file's arrays and includes make more than " + std::to_string(kMaxScenePolygons) +
               " polygons");
    Polygon p;
    p.vertices = poly;
    p.material = material;
    p.group = objects_.empty() ? std::string() : objects_.back();
    p.source_line = line;
    scene_.polygons.push_back(p);
    if (materials_[material_].sides != 1)
      add_back_copy(scene_, std::move(p), material, back_copies_);
  }

  void tessellate(const std::string& file, int line, const std::vector<std::string>& w,
                  const Transform& xf) {
    const std::string& e = w[0];
    constexpr int kSegments = 16;
    auto need = [&](std::size_t n) {
      if (w.size() != n) fail(file, line, e + ": wrong number of arguments");
    };
    auto frame = [](Vec3 axis, Vec3& u, Vec3& v) { tangent_frame(normalize(axis), u, v); };
    // A band of quads between two circles (centres c0, c1, radii r0, r1).
    auto band = [&](Vec3 c0, double r0, Vec3 c1, double r1, Vec3 axis, bool outward) {
      Vec3 u, v;
      frame(axis, u, v);
      for (int s = 0; s < kSegments; ++s) {
        const double a0 = 2 * kPi * s / kSegments, a1 = 2 * kPi * (s + 1) / kSegments;
        const Vec3 d0 = u * std::cos(a0) + v * std::sin(a0),
                   d1 = u * std::cos(a1) + v * std::sin(a1);
        std::vector<Vec3> q = {c0 + d0 * r0, c0 + d1 * r0, c1 + d1 * r1, c1 + d0 * r1};
        if (!outward) std::reverse(q.begin(), q.end());
        q.erase(std::unique(q.begin(), q.end(), [](Vec3 a, Vec3 b) { return length(a - b) == 0; }),
                q.end());
        for (Vec3& p : q) p = xf.apply(p);
        if (q.size() >= 3) add_polygon(q, file, line, xf);
      }
    };
    if (e == "sph") {
      need(3);
      const Vec3 c = vertex(file, line, w[1]).p;
      const double r = number(file, line, w[2]);
      const int rings = kSegments / 2;
      for (int k = 0; k < rings; ++k) {
        const double t0 = kPi * k / rings - kPi / 2, t1 = kPi * (k + 1) / rings - kPi / 2;
        band(c + Vec3{0, 0, std::fabs(r) * std::sin(t0)}, std::fabs(r) * std::cos(t0),
             c + Vec3{0, 0, std::fabs(r) * std::sin(t1)}, std::fabs(r) * std::cos(t1), {0, 0, 1},
             r > 0);
      }
    } else if (e == "cyl" || e == "cone") {
      need(e == "cyl" ? 4 : 5);
      const Vec3 a = vertex(file, line, w[1]).p;
      const double r0 = number(file, line, w[2]);
      const Vec3 b = vertex(file, line, w[3]).p;
      const double r1 = e == "cyl" ? r0 : number(file, line, w[4]);
      if (length(b - a) == 0) fail(file, line, e + " with coincident end points");
      band(a, std::fabs(r0), b, std::fabs(r1), b - a, r0 >= 0 && r1 >= 0);
    } else if (e == "ring") {
      need(4);
      const Vertex& c = vertex(file, line, w[1]);
      if (length(c.n) == 0) fail(file, line, "ring centre needs a normal");
      const double r0 = number(file, line, w[2]), r1 = number(file, line, w[3]);
      // An annulus in the plane: a band whose two circles share the centre.
      band(c.p, r1, c.p, r0, c.n, true);
    } else if (e == "torus") {
      // torus vc rmin rmax: the ring's inner and outer radius (MGF 2.0; as
      // RenderPark's parser from the MGF distribution reads them), so a
      // tube of radius (rmax - rmin) / 2 around a circle of radius
      // (rmin + rmax) / 2. Both negative (or rmin zero): inward normals.
      need(4);
      const Vertex& c = vertex(file, line, w[1]);
      if (length(c.n) == 0) fail(file, line, "torus centre needs a normal");
      const double rmin = number(file, line, w[2]), rmax = number(file, line, w[3]);
      if ((rmin < 0 && rmax > 0) || (rmin > 0 && rmax < 0) || !(std::fabs(rmax) > std::fabs(rmin)))
        fail(file, line, "torus needs |rmax| > |rmin| and radii of one sign");
      const double R = 0.5 * (std::fabs(rmin) + std::fabs(rmax)),
                   r = 0.5 * (std::fabs(rmax) - std::fabs(rmin));
      const Vec3 n = normalize(c.n);
      for (int k = 0; k < kSegments; ++k) {
        const double t0 = 2 * kPi * k / kSegments, t1 = 2 * kPi * (k + 1) / kSegments;
        band(c.p + n * (r * std::sin(t0)), R + r * std::cos(t0), c.p + n * (r * std::sin(t1)),
             R + r * std::cos(t1), n, rmax > 0);
      }
    } else if (e == "prism") {
      if (w.size() < 5) fail(file, line, "prism needs at least three vertices and a length");
      std::vector<Vec3> base;
      for (std::size_t s = 1; s + 1 < w.size(); ++s) base.push_back(vertex(file, line, w[s]).p);
      const double length_ = number(file, line, w.back());
      const Vec3 offset = normalize(newell_vector(base)) * (-length_);
      std::vector<Vec3> top, b2 = base;
      for (Vec3 p : base) top.push_back(p + offset);
      std::reverse(top.begin(), top.end());
      auto out = [&](std::vector<Vec3> q) {
        for (Vec3& p : q) p = xf.apply(p);
        add_polygon(std::move(q), file, line, xf);
      };
      out(b2);
      out(top);
      for (std::size_t s = 0; s < base.size(); ++s) {
        const Vec3 a = base[s], b = base[(s + 1) % base.size()];
        out({b, a, a + offset, b + offset});
      }
    }
  }

  static constexpr std::size_t kMaxCopies = 1'000'000;
  static constexpr std::size_t kMaxStatements = 20'000'000;
  static constexpr int kMaxNesting = 64;

  Scene& scene_;
  int depth_ = 0;
  int nesting_ = 0;
  std::size_t statements_ = 0;
  std::size_t copies_in_force_ = 1;  // copies the enclosing arrays make of this statement
  std::map<std::string, Vertex> vertices_;
  std::string current_vertex_;
  std::map<std::string, MgfMaterial> materials_;
  std::map<std::string, std::pair<std::string, int>> material_lines_;
  std::string material_;
  std::map<std::string, std::uint32_t> material_index_;
  std::map<std::string, Colour> colours_{{"", Colour{}}};
  std::string colour_;
  std::vector<std::string> objects_;
  std::set<std::string> ignored_;
  bool specular_warned_ = false, cspec_warned_ = false;
  std::vector<std::size_t> back_copies_;
  std::string degenerate_cxy_;
};

}  // namespace

Scene load_mgf(const std::string& path) {
  Scene scene;
  scene.source = path;
  MgfReader reader(scene);
  reader.read_file(path, Transform{}, 0);
  reader.finish();
  if (scene.polygons.empty()) throw InputError(path, "no faces in the file");
  return scene;
}

}  // namespace rad::mesh
