#include "radiosity/bench.h"

#include "mesh/triangle_locator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <set>

#include "mesh/atomic_file.h"
#include "mesh/cornell.h"
#include "mesh/mesher.h"
#include "parallel/threading.h"
#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"
#include "radiosity/render.h"
#include "radiosity/sampling.h"
#include "radiosity/svg_plot.h"

namespace rad {

std::vector<BenchCase> default_sweep(const mesh::Scene& scene, const SweepOptions& sweep) {
  const bool quick = sweep.quick;
  const double diagonal = scene.bounds().diagonal();
  // The hierarchical curves' tolerance, with elements split no finer than
  // it (and than 2e-5 of the area).
  auto set_epsilon = [](HierarchicalOptions& h, double eps) {
    h.epsilon = eps;
    h.min_area = std::min(2e-5, eps);
  };
  std::vector<BenchCase> cases;
  const std::vector<double> divisions =
      quick ? std::vector<double>{6, 10} : std::vector<double>{6, 9, 13, 20, 28, 40};
  auto add = [&](const std::string& method, double division, FormFactorOptions ff,
                 SolverKind solver) {
    SceneSolveOptions o;
    o.mesh.max_edge = diagonal / division;
    o.form_factors = ff;
    o.solve.solver = solver;
    o.solve.tolerance = 1e-6;
    cases.push_back({method, "diag/" + std::to_string(static_cast<int>(division)), o});
  };
  for (double d : divisions) add("raytrace", d, {}, SolverKind::GaussSeidel);
  for (double d : divisions) {
    if (d > 20) continue;  // analytic rows at 28 take minutes on 2 cores
    add("analytic", d, {.method = FormFactorMethod::Analytic}, SolverKind::GaussSeidel);
  }
  for (double d : divisions) {
    if (d > 20) continue;
    add("hemicube-64", d, {.method = FormFactorMethod::Hemicube, .hemicube_resolution = 64},
        SolverKind::GaussSeidel);
  }
  // The solver's default among them, with its own options (its min_area
  // is not its epsilon): the point a user's plain solve gets.
  const double default_eps = HierarchicalOptions{}.epsilon;
  for (double eps : quick ? std::vector<double>{1e-4, 2e-5}
                          : std::vector<double>{1e-4, 3e-5, 1e-5, default_eps, 1e-6}) {
    SceneSolveOptions o;
    o.solve.solver = SolverKind::Hierarchical;
    if (eps != default_eps) set_epsilon(o.hierarchical, eps);
    char label[32];
    std::snprintf(label, sizeof label, "eps=%.0e", eps);
    cases.push_back({"hierarchical", label, o});
  }
  // Adaptive meshing from diag/10 with full rows: a curve over patch budgets.
  for (std::size_t budget : quick ? std::vector<std::size_t>{1500, 3000}
                                  : std::vector<std::size_t>{1500, 3000, 6000, 12000}) {
    SceneSolveOptions o;
    o.solve.tolerance = 1e-6;
    o.adaptive = {.enabled = true, .max_patches = budget};
    cases.push_back({"adaptive", "max=" + std::to_string(budget), o});
  }
  // Fine uniform top elements with planar cluster receivers (the scaling
  // configuration of docs/performance.md).
  for (double division : quick ? std::vector<double>{24} : std::vector<double>{24, 48, 96}) {
    SceneSolveOptions o;
    o.solve.solver = SolverKind::Hierarchical;
    o.hierarchical.top_edge = diagonal / division;
    o.hierarchical.cluster_receivers = true;
    cases.push_back(
        {"hierarchical-receivers", "top=diag/" + std::to_string(static_cast<int>(division)), o});
  }
  // The hierarchical solver with variation passes (leaf budgets as
  // multiples of its uniform solve's leaves), and with its top elements
  // re-meshed each pass instead (budgets as multiples of the loop's start
  // mesh, diagonal / 10: scenes of many polygons, corridor.mgf's 11,361 top
  // elements, start beyond any fixed budget that suits the Cornell box's
  // 1,117). The passes also at 1.5x: a pass costs what it refines, so
  // small budgets are the cheap end of their curve.
  for (const bool remesh : {false, true})
    for (double growth : quick    ? std::vector<double>{2}
                         : remesh ? std::vector<double>{2, 4, 8}
                                  : std::vector<double>{1.5, 2, 4, 8}) {
      SceneSolveOptions o;
      o.solve.solver = SolverKind::Hierarchical;
      if (sweep.adaptive_epsilon > 0) set_epsilon(o.hierarchical, sweep.adaptive_epsilon);
      o.adaptive = {.enabled = true,
                    .max_patches = std::size_t{5'000'000},
                    .max_growth_over_start = growth,
                    .remesh_hierarchical = remesh};
      char label[64];
      std::snprintf(label, sizeof label, "max=%gx", growth);
      if (sweep.adaptive_epsilon > 0)
        std::snprintf(label + std::strlen(label), sizeof label - std::strlen(label), " eps=%.0e",
                      sweep.adaptive_epsilon);
      cases.push_back({remesh ? "hierarchical-remesh" : "hierarchical-adaptive", label, o});
    }
  if (!quick) {
    for (SolverKind s : {SolverKind::BlockGaussSeidel, SolverKind::Jacobi, SolverKind::Southwell})
      add("raytrace+" + solver_name(s), 20, {}, s);
  }
  return cases;
}

std::vector<SurfacePoint> bench_points(const mesh::Scene& scene, int count, std::uint64_t seed) {
  // The outline triangles of the polygons, sampled by area.
  const mesh::PatchMesh outline = mesh::mesh_outlines(scene);
  std::vector<double> cdf;
  double total = 0;
  for (std::uint32_t p = 0; p < outline.patch_count(); ++p) {
    total += outline.area({p});
    cdf.push_back(total);
  }
  std::vector<SurfacePoint> points;
  SampleStream rng(seed, 0x6265);
  for (int k = 0; k < count; ++k) {
    const double u = (k + rng.next()) / count * total;  // stratified over the area
    const std::uint32_t p = static_cast<std::uint32_t>(std::min<std::size_t>(
        std::upper_bound(cdf.begin(), cdf.end(), u) - cdf.begin(), cdf.size() - 1));
    const Vec3 x = sample_triangle(outline.triangle({p}), rng.next(), rng.next());
    points.push_back({x, outline.normal({p}), k + 1});
  }
  return points;
}

std::vector<std::int64_t> patches_at(const mesh::PatchMesh& solved,
                                     const std::vector<SurfacePoint>& points) {
  std::vector<std::array<Vec3, 3>> triangles(solved.patch_count());
  std::vector<Vec3> normals(solved.patch_count());
  for (std::uint32_t p = 0; p < solved.patch_count(); ++p)
    triangles[p] = solved.triangle({p}), normals[p] = solved.normal({p});
  const mesh::TriangleLocator locator(std::move(triangles));
  std::vector<std::int64_t> found;
  for (const SurfacePoint& point : points)
    found.push_back(locator
                        .nearest(point.position,
                                 [&](std::uint32_t p) {
                                   return mesh::on_hinted_side(point.normal, normals[p]);
                                 })
                        .triangle);
  return found;
}

double local_error_scale(double mean, double reference) {
  return std::max(mean, reference);
}

namespace {

// The smooth radiosity's luminance at x on a patch: the vertices' values
// by x's barycentrics (clamped into the triangle).
double smooth_luminance(const mesh::PatchMesh& m, mesh::PatchId patch, Vec3 x) {
  const auto t = m.triangle(patch);
  const auto c = m.corners(patch);
  const Vec3 n = cross(t[1] - t[0], t[2] - t[0]);
  const double twice = dot(n, n);
  std::array<double, 3> w;
  for (int k = 0; k < 3; ++k)
    w[k] = twice > 0
               ? std::max(0.0, dot(cross(t[(k + 2) % 3] - t[(k + 1) % 3], x - t[(k + 1) % 3]), n) /
                                   twice)
               : 1.0 / 3;
  const double sum = w[0] + w[1] + w[2];
  double value = 0;
  for (int k = 0; k < 3; ++k)
    value += (sum > 0 ? w[k] / sum : 1.0 / 3) * m.vertex_radiosity(c[k]).luminance();
  return value;
}

// The errors of per-point values against the reference (NaN: no patch).
PointErrors point_errors(std::vector<double> values, const std::vector<std::string>& surfaces,
                         const std::vector<ReferenceEstimate>& reference) {
  // Relative to the mean reference radiosity over the points, so that dark
  // points (blocked corners) do not dominate with huge ratios.
  double mean = 0;
  for (const auto& r : reference) mean += r.radiosity.luminance() / reference.size();
  PointErrors e;
  double sum_sq = 0, local_sq = 0;
  std::vector<double> differences;
  std::map<std::string, std::pair<double, int>> by_surface;
  for (std::size_t k = 0; k < values.size(); ++k) {
    if (std::isnan(values[k])) continue;
    const double truth = reference[k].radiosity.luminance();
    const double difference = std::fabs(values[k] - truth);
    const double error = difference / mean;
    const double local = difference / local_error_scale(mean, truth);
    sum_sq += error * error;
    local_sq += local * local;
    e.max = std::max(e.max, error);
    differences.push_back(difference);
    auto& s = by_surface[surfaces[k]];
    s.first += error * error;
    ++s.second;
  }
  const double n = static_cast<double>(values.size());
  e.rms = values.empty() ? 0 : std::sqrt(sum_sq / n);
  e.rms_local = values.empty() ? 0 : std::sqrt(local_sq / n);
  // The median absolute error over the median reference luminance.
  auto median = [](std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  std::vector<double> truths;
  for (const auto& r : reference) truths.push_back(r.radiosity.luminance());
  const double typical = median(truths);
  e.median = typical > 0 ? median(differences) / typical : 0.0;
  for (const auto& [name, s] : by_surface) e.surface_rms[name] = std::sqrt(s.first / s.second);
  e.values = std::move(values);
  return e;
}

}  // namespace

void measure_error(const mesh::PatchMesh& solved, const std::vector<SurfacePoint>& points,
                   const std::vector<ReferenceEstimate>& reference, BenchResult& result) {
  const std::vector<std::int64_t> found = patches_at(solved, points);
  std::vector<double> flat(points.size(), std::nan("")), smooth(points.size(), std::nan(""));
  result.point_surfaces.assign(points.size(), "");
  for (std::size_t k = 0; k < points.size(); ++k) {
    if (found[k] < 0) continue;
    const mesh::PatchId patch{static_cast<std::uint32_t>(found[k])};
    result.point_surfaces[k] = solved.surface_names[solved.surface(patch)];
    flat[k] = solved.radiosity(patch).luminance();
    smooth[k] = smooth_luminance(solved, patch, reference[k].position);
  }
  result.flat = point_errors(std::move(flat), result.point_surfaces, reference);
  result.smooth = point_errors(std::move(smooth), result.point_surfaces, reference);
}

BenchResult run_case(const mesh::Scene& scene, const BenchCase& c,
                     const std::vector<SurfacePoint>& points,
                     const std::vector<ReferenceEstimate>& reference) {
  const SceneSolution s = solve_scene(scene, c.options);
  BenchResult r;
  r.method = c.method;
  r.label = c.label;
  r.patches = s.mesh.patch_count();
  r.links = s.links;
  r.form_factor_bytes = s.form_factor_bytes;
  r.rays = s.rays;
  r.iterations = s.solve.iterations;
  r.residual = s.solve.residual;
  r.stage_seconds = s.stage_seconds;
  for (const auto& [stage, seconds] : s.stage_seconds) r.seconds += seconds;
  measure_error(s.mesh, points, reference, r);
  return r;
}

void write_results_csv(const std::vector<BenchResult>& results, const std::string& path) {
  mesh::AtomicFile file(path);
  std::ofstream& out = file.stream(std::ios::out);
  // The unprefixed errors are the patch values' (as in earlier runs), the
  // smooth_ ones the interpolated vertex radiosity's (what users see).
  const char* errors =
      "rms_rel_error,max_rel_error,surface_rms_rel_error,median_rel_error,rms_local_error";
  out << "method,label,patches,links,form_factor_bytes,rays,iterations,residual,mesh_s,"
         "form_factors_s,solve_s,total_s,"
      << errors
      << ",smooth_rms_rel_error,smooth_max_rel_error,smooth_surface_rms_rel_error,"
         "smooth_median_rel_error,smooth_rms_local_error\n";
  auto write_errors = [&](const PointErrors& e) {
    out << e.rms << ',' << e.max << ",\"";
    bool first = true;
    for (const auto& [name, rms] : e.surface_rms) {
      out << (first ? "" : ";") << name << '=' << rms;
      first = false;
    }
    out << "\"," << e.median << ',' << e.rms_local;
  };
  for (const BenchResult& r : results) {
    auto stage = [&](const char* s) {
      return r.stage_seconds.contains(s) ? r.stage_seconds.at(s) : 0.0;
    };
    out << r.method << ',' << r.label << ',' << r.patches << ',' << r.links << ','
        << r.form_factor_bytes << ',' << r.rays << ',' << r.iterations << ',' << r.residual << ','
        << stage("mesh") << ',' << stage("form_factors") << ',' << stage("solve") << ','
        << r.seconds << ',';
    write_errors(r.flat);
    out << ',';
    write_errors(r.smooth);
    out << '\n';
  }
  file.commit();
}

void write_points_csv(const std::vector<SurfacePoint>& points,
                      const std::vector<ReferenceEstimate>& reference,
                      const std::vector<BenchResult>& results, const std::string& path) {
  mesh::AtomicFile file(path);
  std::ofstream& out = file.stream(std::ios::out);
  out.precision(7);
  // Per case its patch value, then its smooth value (":smooth").
  out << "x,y,z,nx,ny,nz,surface,reference,reference_stderr";
  for (const BenchResult& r : results)
    out << ',' << r.method << ':' << r.label << ',' << r.method << ':' << r.label << ":smooth";
  out << '\n';
  for (std::size_t k = 0; k < points.size(); ++k) {
    const SurfacePoint& p = points[k];
    std::string surface;
    for (const BenchResult& r : results)
      if (surface.empty() && k < r.point_surfaces.size()) surface = r.point_surfaces[k];
    out << p.position.x << ',' << p.position.y << ',' << p.position.z << ',' << p.normal.x << ','
        << p.normal.y << ',' << p.normal.z << ',' << surface << ','
        << reference[k].radiosity.luminance() << ',' << reference[k].standard_error.luminance();
    auto value = [&](const PointErrors& e) {
      return k < e.values.size() ? e.values[k] : std::nan("");
    };
    for (const BenchResult& r : results) out << ',' << value(r.flat) << ',' << value(r.smooth);
    out << '\n';
  }
  file.commit();
}

void write_error_plot_svg(const std::vector<BenchResult>& results, const std::string& title,
                          double noise_floor, const std::string& path) {
  double t_lo = INFINITY, t_hi = 0, e_lo = INFINITY, e_hi = 0;
  for (const BenchResult& r : results) {
    if (r.seconds <= 0 || r.smooth.rms <= 0) continue;
    t_lo = std::min(t_lo, r.seconds), t_hi = std::max(t_hi, r.seconds);
    e_lo = std::min(e_lo, r.smooth.rms), e_hi = std::max(e_hi, r.smooth.rms);
  }
  if (noise_floor > 0) e_lo = std::min(e_lo, noise_floor);
  if (!(t_hi > 0)) t_lo = 0.01, t_hi = 1, e_lo = 0.001, e_hi = 1;
  const LogLogPlot plot(t_lo, t_hi, e_lo, e_hi);
  mesh::AtomicFile file(path);
  std::ofstream& out = file.stream(std::ios::out);
  plot.begin(out, title, "time (s, mesh + form factors + solve)",
             "RMS relative error (smooth shading)");
  if (noise_floor > 0) plot.level(out, noise_floor, "reference noise");
  std::vector<std::string> methods;
  for (const BenchResult& r : results)
    if (std::find(methods.begin(), methods.end(), r.method) == methods.end())
      methods.push_back(r.method);
  for (std::size_t m = 0; m < methods.size(); ++m) {
    std::vector<const BenchResult*> curve;
    for (const BenchResult& r : results)
      if (r.method == methods[m] && r.seconds > 0 && r.smooth.rms > 0) curve.push_back(&r);
    std::sort(curve.begin(), curve.end(), [](auto* a, auto* b) { return a->seconds < b->seconds; });
    std::vector<std::pair<double, double>> points;
    for (const BenchResult* r : curve) points.push_back({r->seconds, r->smooth.rms});
    plot.series(out, m, methods[m], points);
  }
  out << "</svg>\n";
  file.commit();
}

double raw_occlusion_throughput(const mesh::PatchMesh& mesh, std::uint64_t rays) {
  const PatchSet patches = PatchSet::from_mesh(mesh);
  const RayCaster caster(patches);
  const std::size_t n = patches.size();
  const std::size_t chunk = 4096;
  std::vector<std::uint64_t> cast((rays + chunk - 1) / chunk, 0);
  Stopwatch clock;
  // Segments between random points of random pairs of patches that face
  // each other, the pairs the form-factor rows shoot between.
  parallel::for_chunks(rays, chunk, [&](std::size_t begin, std::size_t end) {
    SampleStream rng(7, begin);
    std::uint64_t count = 0;
    for (std::size_t r = begin; r < end; ++r) {
      const std::size_t a = static_cast<std::size_t>(rng.next() * n),
                        b = static_cast<std::size_t>(rng.next() * n);
      const Vec3 d = patches.centroids[b] - patches.centroids[a];
      if (dot(patches.normals[a], d) <= 0 || dot(patches.normals[b], d) >= 0) continue;
      const Vec3 from = sample_triangle(patches.triangles[a], rng.next(), rng.next()) +
                        patches.normals[a] * caster.offset();
      const Vec3 to = sample_triangle(patches.triangles[b], rng.next(), rng.next()) +
                      patches.normals[b] * caster.offset();
      (void)caster.occluded(from, to);  // an Embree call: never optimised away
      ++count;
    }
    cast[begin / chunk] = count;
  });
  const double seconds = clock.seconds();
  std::uint64_t total = 0;
  for (std::uint64_t c : cast) total += c;
  return static_cast<double>(total) / seconds;
}

}  // namespace rad
