#include "radiosity/reference.h"

#include "mesh/triangle_locator.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>

#include "mesh/atomic_file.h"
#include "mesh/input_error.h"
#include "mesh/mesher.h"
#include "parallel/threading.h"
#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"
#include "radiosity/sampling.h"

namespace rad {

std::vector<SurfacePoint> read_points(const std::string& path) {
  require_input_file(path);
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open file");
  std::vector<SurfacePoint> points;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::istringstream words(line);
    std::vector<double> values;
    std::string word;
    while (words >> word) {
      char* end = nullptr;
      const double v = std::strtod(word.c_str(), &end);
      if (end == word.c_str() || *end != '\0' || !std::isfinite(v))
        throw InputError(path, number, "'" + word + "' is not a finite number");
      values.push_back(v);
    }
    if (values.empty()) continue;
    if (values.size() != 3 && values.size() != 6)
      throw InputError(path, number,
                       "expected 'x y z' or 'x y z nx ny nz', got " +
                           std::to_string(values.size()) + " numbers");
    SurfacePoint p{{values[0], values[1], values[2]}, {}, number};
    if (values.size() == 6) {
      p.normal = normalize(Vec3{values[3], values[4], values[5]});
      if (length(p.normal) == 0) throw InputError(path, number, "normal is zero");
    }
    points.push_back(p);
  }
  if (points.empty()) throw InputError(path, "no points in the file");
  return points;
}

namespace {

struct Emitters {
  std::vector<std::uint32_t> patch;
  std::vector<double> cdf;  // by emitted power A E (summed channels)
  double total = 0;
};

class PathTracer {
 public:
  PathTracer(const PatchSet& p, const RayCaster& r) : patches_(p), rays_(r) {
    for (std::uint32_t i = 0; i < p.size(); ++i) {
      const double power = p.areas[i] * p.emission[i].sum();
      if (power <= 0) continue;
      emitters_.total += power;
      emitters_.patch.push_back(i);
      emitters_.cdf.push_back(emitters_.total);
    }
  }

  // One path's estimate of the reflected part of B at x on patch `patch`:
  // B(x) - E(x) = rho(x) int B(y) cos / pi dw.
  Rgb reflected(Vec3 x, std::uint32_t patch, SampleStream& rng) const {
    Rgb result;
    Rgb throughput = patches_.reflectance[patch];
    for (int depth = 0; depth < 1000; ++depth) {
      const Vec3 n = patches_.normals[patch];
      const Vec3 lifted = x + n * rays_.offset();
      // Next-event estimation: a point on an emitter, chosen by power.
      if (emitters_.total > 0) {
        const double u = rng.next() * emitters_.total;
        const std::size_t k = std::min<std::size_t>(
            std::upper_bound(emitters_.cdf.begin(), emitters_.cdf.end(), u) - emitters_.cdf.begin(),
            emitters_.cdf.size() - 1);
        const std::uint32_t e = emitters_.patch[k];
        const Vec3 y = sample_triangle(patches_.triangles[e], rng.next(), rng.next());
        const Vec3 d = y - x;
        const double r2 = dot(d, d);
        const double cos_x = dot(n, d), cos_y = -dot(patches_.normals[e], d);
        if (e != patch && cos_x > 0 && cos_y > 0 &&
            !rays_.occluded(lifted, y + patches_.normals[e] * rays_.offset())) {
          // Radiance E/pi; pdf of y per area = A_e E_e / total / A_e. Weighted
          // against the cosine sampling below by the power heuristic (Veach
          // 1997, ch. 9), which tames the 1/r^2 of emitters near x.
          const double distance = std::sqrt(r2);
          const double pdf_area = patches_.emission[e].sum() / emitters_.total;
          const double pdf_light = pdf_area * r2 * distance / cos_y;  // per solid angle
          const double pdf_cosine = cos_x / distance / std::numbers::pi;
          const double weight =
              pdf_light * pdf_light / (pdf_light * pdf_light + pdf_cosine * pdf_cosine);
          const double g = cos_x * cos_y / (r2 * r2) / std::numbers::pi / pdf_area * weight;
          for (int c = 0; c < 3; ++c) result[c] += throughput[c] * patches_.emission[e][c] * g;
        }
      }
      // Continue by a cosine-weighted direction: the estimator of
      // rho int B cos/pi dw is rho B(y) with this pdf.
      const double r1 = rng.next(), r2 = rng.next();
      const Vec3 dir = cosine_direction(n, r1, r2);
      const RayHit hit = rays_.intersect(lifted, dir);
      if (!hit.hit) break;
      if (dot(patches_.normals[hit.patch], dir) >= 0) break;  // back faces absorb
      const std::uint32_t from = patch;
      patch = hit.patch;
      const auto& tri = patches_.triangles[patch];
      const Vec3 y = tri[0] * (1 - hit.u - hit.v) + tri[1] * hit.u + tri[2] * hit.v;
      // An emitter hit by the cosine-sampled ray: the other half of the MIS.
      if (patches_.emission[patch].max() > 0 && patch != from) {
        const Vec3 d = y - x;
        const double r2d = dot(d, d), distance = std::sqrt(r2d);
        const double cos_y = -dot(patches_.normals[patch], d) / distance;
        const double pdf_cosine = dot(n, d) / distance / std::numbers::pi;
        const double pdf_light = patches_.emission[patch].sum() / emitters_.total * r2d / cos_y;
        const double weight =
            pdf_cosine * pdf_cosine / (pdf_cosine * pdf_cosine + pdf_light * pdf_light);
        for (int c = 0; c < 3; ++c)
          result[c] += throughput[c] * patches_.emission[patch][c] * weight;
      }
      x = y;
      for (int c = 0; c < 3; ++c) throughput[c] *= patches_.reflectance[patch][c];
      // Russian roulette after two bounces, survival by throughput.
      if (depth >= 2) {
        const double survive = std::min(0.95, throughput.max());
        if (survive <= 0 || rng.next() >= survive) break;
        for (int c = 0; c < 3; ++c) throughput[c] /= survive;
      }
    }
    return result;
  }

 private:
  const PatchSet& patches_;
  const RayCaster& rays_;
  Emitters emitters_;
};

}  // namespace

std::vector<ReferenceEstimate> estimate_radiosity(const mesh::Scene& scene,
                                                  const std::vector<SurfacePoint>& points,
                                                  const ReferenceOptions& options,
                                                  const ProgressFn& progress) {
  const mesh::PatchMesh geometry = mesh::mesh_outlines(scene);
  const PatchSet patches = PatchSet::from_mesh(geometry);
  const RayCaster rays(patches);
  const PathTracer tracer(patches, rays);
  const double tolerance = options.snap_tolerance * patches.scale;

  struct Snapped {
    Vec3 x;
    std::uint32_t patch;
  };
  std::vector<Snapped> snapped(points.size());
  const mesh::TriangleLocator locator(patches.triangles);
  for (std::size_t k = 0; k < points.size(); ++k) {
    const Vec3 p = points[k].position - patches.origin;
    const Vec3 n = points[k].normal;
    const auto hit = locator.nearest(
        p, [&](std::uint32_t i) { return mesh::on_hinted_side(n, patches.normals[i]); });
    const double best = hit.distance;
    if (hit.triangle >= 0) snapped[k] = {hit.point, static_cast<std::uint32_t>(hit.triangle)};
    if (!(best <= tolerance))
      throw InputError(
          options.points_file, points[k].line,
          "point is " +
              (std::isfinite(best) ? std::to_string(best) : std::string("infinitely far")) +
              " from the nearest surface (tolerance " + std::to_string(tolerance) + ")");
  }

  // Chunks of paths with their own random streams, combined in order:
  // deterministic for any thread count.
  constexpr int kChunk = 256;
  const int samples = std::max(1, options.samples);
  const int chunks = (samples + kChunk - 1) / kChunk;
  struct Moments {
    Rgb sum, sum_sq;
  };
  std::vector<Moments> moments(points.size() * chunks);
  ProgressCounter counter(progress, "reference", moments.size());
  parallel::for_each_index(moments.size(), 1, [&](std::size_t task) {
    const std::size_t k = task / chunks, chunk = task % chunks;
    SampleStream rng(options.seed, k, chunk + 1);
    Moments m;
    const int begin = static_cast<int>(chunk) * kChunk, end = std::min(samples, begin + kChunk);
    for (int s = begin; s < end; ++s) {
      const Rgb v = tracer.reflected(snapped[k].x, snapped[k].patch, rng);
      for (int c = 0; c < 3; ++c) {
        m.sum[c] += v[c];
        m.sum_sq[c] += v[c] * v[c];
      }
    }
    moments[task] = m;
    counter.add(1);
  });
  counter.finish();

  std::vector<ReferenceEstimate> out(points.size());
  for (std::size_t k = 0; k < points.size(); ++k) {
    Moments total;
    for (int chunk = 0; chunk < chunks; ++chunk)
      for (int c = 0; c < 3; ++c) {
        total.sum[c] += moments[k * chunks + chunk].sum[c];
        total.sum_sq[c] += moments[k * chunks + chunk].sum_sq[c];
      }
    out[k].position = snapped[k].x + patches.origin;
    for (int c = 0; c < 3; ++c) {
      const double mean = total.sum[c] / samples;
      const double var = std::max(0.0, total.sum_sq[c] / samples - mean * mean) * samples /
                         std::max(1, samples - 1);
      out[k].radiosity[c] = patches.emission[snapped[k].patch][c] + mean;
      out[k].standard_error[c] = std::sqrt(var / samples);
    }
  }
  return out;
}

void write_reference_csv(const std::vector<ReferenceEstimate>& estimates, const std::string& path) {
  mesh::AtomicFile file(path);
  std::ofstream& out = file.stream(std::ios::out);
  out.precision(10);
  out << "x,y,z,radiosity_r,radiosity_g,radiosity_b,stderr_r,stderr_g,stderr_b\n";
  for (const ReferenceEstimate& e : estimates) {
    out << e.position.x << ',' << e.position.y << ',' << e.position.z;
    for (int c = 0; c < 3; ++c) out << ',' << e.radiosity[c];
    for (int c = 0; c < 3; ++c) out << ',' << e.standard_error[c];
    out << '\n';
  }
  file.commit();
}

std::vector<ReferenceEstimate> read_reference_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open file");
  std::string line;
  std::getline(in, line);
  if (line.rfind("x,y,z,radiosity_r", 0) != 0)
    throw InputError(path, 1, "not a reference CSV (bad header)");
  std::vector<ReferenceEstimate> out;
  for (int number = 2; std::getline(in, line); ++number) {
    if (line.empty()) continue;
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream words(line);
    ReferenceEstimate e;
    if (!(words >> e.position.x >> e.position.y >> e.position.z >> e.radiosity[0] >>
          e.radiosity[1] >> e.radiosity[2] >> e.standard_error[0] >> e.standard_error[1] >>
          e.standard_error[2]))
      throw InputError(path, number, "expected 9 numbers");
    out.push_back(e);
  }
  return out;
}

}  // namespace rad
