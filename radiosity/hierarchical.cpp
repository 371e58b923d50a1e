#include "radiosity/hierarchical.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "mesh/mesher.h"
#include "parallel/threading.h"
#include "radiosity/form_factor.h"
#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"
#include "radiosity/sampling.h"
#include "radiosity/scene_solver.h"
#include "radiosity/shading.h"

namespace rad {

namespace {

struct Element {
  std::array<Vec3, 3> triangle;  // local coordinates of the ray caster's frame
  Vec3 normal, centroid;
  double area = 0;
  std::uint32_t surface = 0;
  std::int32_t parent = -1, first_child = -1;  // four children, contiguous
  Rgb rho, emission;
  Rgb radiosity;  // at this level (area mean of its leaves after pull)
  Rgb gathered;   // rho * sum over its links of F B, this sweep
};

struct Link {
  std::uint32_t receiver, source;
  float form_factor;  // unoccluded point-to-triangle factor times visibility
  float visibility;   // fraction of unblocked rays
};

class Hierarchy {
 public:
  Hierarchy(const PatchSet& top, const RayCaster& rays, const HierarchicalOptions& o)
      : rays_(rays), options_(o) {
    for (std::size_t i = 0; i < top.size(); ++i) {
      Element e;
      e.triangle = top.triangles[i];
      e.normal = top.normals[i];
      e.centroid = top.centroids[i];
      e.area = top.areas[i];
      e.surface = top.surface[i];
      e.rho = top.reflectance[i];
      e.emission = top.emission[i];
      e.radiosity = e.emission;
      elements_.push_back(e);
      total_area_ += e.area;
      emitted_ += e.area * e.emission.max();
    }
    top_count_ = elements_.size();
  }

  std::size_t top_count() const { return top_count_; }
  const std::vector<Element>& elements() const { return elements_; }
  std::size_t link_count() const { return links_.size(); }
  std::uint64_t rays() const { return rays_cast_; }

  // Initial links: every pair of top elements that face each other.
  void link_top_level() {
    std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs;
    for (std::uint32_t i = 0; i < top_count_; ++i)
      for (std::uint32_t j = 0; j < top_count_; ++j)
        if (i != j && facing(i, j)) pairs.push_back({i, j});
    links_ = make_links(pairs);
  }

  // One refinement pass over all links with the current radiosities, in
  // rounds: decide every link's split in parallel, subdivide serially (in
  // link order, so element numbering is deterministic), create the child
  // links in parallel. Returns the number of links refined.
  std::size_t refine() {
    std::vector<Link> next, current = links_;
    next.reserve(links_.size());
    std::size_t refined = 0;
    while (!current.empty()) {
      std::vector<std::int8_t> split(current.size());
      parallel::for_each_index(current.size(), 256, [&](std::size_t k) {
        split[k] = static_cast<std::int8_t>(choose_split(current[k]));
      });
      std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs;
      for (std::size_t k = 0; k < current.size(); ++k) {
        const Link& l = current[k];
        if (split[k] == 0) {
          next.push_back(l);
          continue;
        }
        ++refined;
        const std::uint32_t parent = split[k] == 1 ? l.receiver : l.source;
        subdivide(parent);
        for (int c = 0; c < 4; ++c) {
          const std::uint32_t child = static_cast<std::uint32_t>(elements_[parent].first_child + c);
          const std::uint32_t r = split[k] == 1 ? child : l.receiver,
                              s = split[k] == 1 ? l.source : child;
          if (facing(r, s)) pairs.push_back({r, s});
        }
      }
      current = make_links(pairs);
    }
    // Grouped by receiver for the parallel gather; order fixed by (receiver, source).
    std::sort(next.begin(), next.end(), [](const Link& a, const Link& b) {
      return a.receiver != b.receiver ? a.receiver < b.receiver : a.source < b.source;
    });
    links_.swap(next);
    return refined;
  }

  // Gather over links, then push-pull; Jacobi over elements. Returns the
  // relative change of reflected power.
  double sweep() {
    // Offsets of each receiver's links.
    std::vector<std::size_t> start(elements_.size() + 1, 0);
    for (const Link& l : links_) ++start[l.receiver + 1];
    for (std::size_t i = 0; i < elements_.size(); ++i) start[i + 1] += start[i];
    parallel::for_each_index(elements_.size(), 64, [&](std::size_t i) {
      Rgb g;
      for (std::size_t k = start[i]; k < start[i + 1]; ++k) {
        const Link& l = links_[k];
        const Rgb& b = elements_[l.source].radiosity;
        for (int c = 0; c < 3; ++c) g[c] += l.form_factor * b[c];
      }
      for (int c = 0; c < 3; ++c) g[c] *= elements_[i].rho[c];
      elements_[i].gathered = g;
    });
    double change = 0, power = 0;
    for (std::uint32_t root = 0; root < top_count_; ++root) push_pull(root, Rgb{}, change, power);
    return emitted_ > 0 ? change / std::max(power, emitted_) : 0;
  }

  std::vector<std::uint32_t> leaves() const {
    std::vector<std::uint32_t> out;
    for (std::uint32_t i = 0; i < elements_.size(); ++i)
      if (elements_[i].first_child < 0) out.push_back(i);
    return out;
  }

 private:
  bool facing(std::uint32_t a, std::uint32_t b) const {
    const double tol = 1e-9 * std::sqrt(total_area_);
    const Element& p = elements_[a];
    const Element& q = elements_[b];
    return partly_in_front(p.normal, p.triangle[0], q.triangle, tol) &&
           partly_in_front(q.normal, q.triangle[0], p.triangle, tol);
  }

  // Links for the pairs, in parallel; each a function of its pair only.
  std::vector<Link> make_links(const std::vector<std::pair<std::uint32_t, std::uint32_t>>& pairs) {
    std::vector<Link> links(pairs.size());
    parallel::for_each_index(pairs.size(), 64, [&](std::size_t k) {
      links[k] = make_link(pairs[k].first, pairs[k].second);
    });
    rays_cast_ += static_cast<std::uint64_t>(pairs.size()) *
                  static_cast<std::uint64_t>(std::max(1, options_.visibility_rays));
    return links;
  }

  Link make_link(std::uint32_t r, std::uint32_t s) const {
    const Element& R = elements_[r];
    const Element& S = elements_[s];
    // Lambert's formula (exact inner integral) averaged by quadrature over
    // the smaller of the two, and reciprocity A_R F_RS = A_S F_SR: a fixed
    // rule over a large receiver misses how its factor peaks next to a small
    // nearby source (measured: leaf errors of 25-50% in the furnace).
    const double f =
        S.area < R.area
            ? S.area / R.area * receiver_mean_form_factor(S.triangle, S.normal, R.triangle)
            : receiver_mean_form_factor(R.triangle, R.normal, S.triangle);
    SampleStream rng(options_.seed, r, s + 1);
    int open = 0;
    const int n = std::max(1, options_.visibility_rays);
    for (int k = 0; k < n; ++k) {
      const Vec3 a =
          sample_triangle(R.triangle, rng.next(), rng.next()) + R.normal * rays_.offset();
      const Vec3 b =
          sample_triangle(S.triangle, rng.next(), rng.next()) + S.normal * rays_.offset();
      open += rays_.occluded(a, b) ? 0 : 1;
    }
    const float v = static_cast<float>(open) / n;
    return {r, s, static_cast<float>(f) * v, v};
  }

  // 0: keep; 1: split the receiver; 2: split the source.
  int choose_split(const Link& l) const {
    const Element& R = elements_[l.receiver];
    const Element& S = elements_[l.source];
    const double source = std::max(S.radiosity.max(), S.emission.max());
    const double transported = R.area * l.form_factor * source;
    const bool partial = l.visibility > 0 && l.visibility < 1;
    const double threshold = options_.epsilon * emitted_ * (partial ? 0.1 : 1.0);
    // BFA: the power the link carries bounds the error of the total. It
    // does not bound what a coarse link hands each leaf under its receiver
    // (the receiver's mean factor): near creases single leaves err by 25% in
    // the furnace, and a per-link test on the factor's variation made that
    // worse, as many links just under any per-link threshold add up.
    if (!(transported > threshold)) return 0;
    const double min_area = options_.min_area * total_area_;
    const bool can_r = R.area > min_area, can_s = S.area > min_area;
    if (!can_r && !can_s) return 0;
    if (can_r && (!can_s || R.area >= S.area)) return 1;
    return 2;
  }

  void subdivide(std::uint32_t e) {
    if (elements_[e].first_child >= 0) return;
    const Element parent = elements_[e];
    const auto& t = parent.triangle;
    const Vec3 m01 = (t[0] + t[1]) * 0.5, m12 = (t[1] + t[2]) * 0.5, m20 = (t[2] + t[0]) * 0.5;
    const std::array<std::array<Vec3, 3>, 4> children = {
        {{t[0], m01, m20}, {m01, t[1], m12}, {m20, m12, t[2]}, {m12, m20, m01}}};
    elements_[e].first_child = static_cast<std::int32_t>(elements_.size());
    for (const auto& tri : children) {
      Element c = parent;
      c.triangle = tri;
      c.centroid = (tri[0] + tri[1] + tri[2]) / 3.0;
      c.area = parent.area / 4;
      c.parent = static_cast<std::int32_t>(e);
      c.first_child = -1;
      c.gathered = {};
      elements_.push_back(c);
    }
  }

  // Push the gathered radiosity of the ancestors down, set leaves to
  // E + gathered, pull area-weighted means up (HSA91, section 4).
  Rgb push_pull(std::uint32_t e, Rgb down, double& change, double& power) {
    Element& el = elements_[e];
    const Rgb here = down + el.gathered;
    Rgb up;
    if (el.first_child < 0) {
      up = el.emission + here;
    } else {
      for (int c = 0; c < 4; ++c) {
        const Rgb child = push_pull(static_cast<std::uint32_t>(elements_[e].first_child + c), here,
                                    change, power);
        up = up + child * 0.25;  // children have equal areas
      }
    }
    Element& after = elements_[e];
    if (after.first_child < 0) {
      change += after.area * std::fabs(up.max() - after.radiosity.max());
      power += after.area * up.max();
    }
    after.radiosity = up;
    return up;
  }

  const RayCaster& rays_;
  HierarchicalOptions options_;
  std::vector<Element> elements_;
  std::vector<Link> links_;
  std::size_t top_count_ = 0;
  double total_area_ = 0, emitted_ = 0;
  std::uint64_t rays_cast_ = 0;
};

}  // namespace

mesh::PatchMesh solve_hierarchical(const mesh::Scene& scene, const HierarchicalOptions& options,
                                   HierarchicalStats* stats, const ProgressFn& progress) {
  const double top_edge = options.top_edge > 0 ? options.top_edge : scene.bounds().diagonal() / 6;
  mesh::PatchMesh top_mesh = mesh::mesh_scene(scene, {.max_edge = top_edge});
  const PatchSet top = PatchSet::from_mesh(top_mesh);
  const RayCaster rays(top);
  Hierarchy h(top, rays, options);
  if (progress) progress("hierarchical", 0.0);
  h.link_top_level();
  long long iterations = 0;
  double residual = 0;
  int passes = 0;
  double refine_seconds = 0, sweep_seconds = 0;
  for (int pass = 0; pass < options.refine_passes; ++pass) {
    ++passes;
    Stopwatch clock;
    const std::size_t refined = h.refine();
    refine_seconds += clock.seconds();
    clock.restart();
    for (int it = 0; it < 500; ++it) {
      residual = h.sweep();
      ++iterations;
      if (residual < options.tolerance) break;
    }
    sweep_seconds += clock.seconds();
    if (progress) progress("hierarchical", static_cast<double>(pass + 1) / options.refine_passes);
    if (refined == 0 && pass > 0) break;
  }

  // The leaves as a patch mesh; vertices shared within a surface where they
  // coincide.
  mesh::PatchMesh out;
  out.surface_names = top_mesh.surface_names;
  std::map<std::pair<std::uint32_t, std::array<long long, 3>>, mesh::VertexId> vertex_ids;
  const double grid = 1e-9 * top.scale;
  auto vertex_of = [&](std::uint32_t surface, Vec3 local) {
    const std::array<long long, 3> key = {
        std::llround(local.x / grid), std::llround(local.y / grid), std::llround(local.z / grid)};
    auto [it, inserted] = vertex_ids.try_emplace({surface, key}, mesh::VertexId{});
    if (inserted) it->second = out.add_vertex(local + top.origin);
    return it->second;
  };
  const std::vector<std::uint32_t> leaves = h.leaves();
  for (std::uint32_t leaf : leaves) {
    const Element& e = h.elements()[leaf];
    const mesh::PatchId p =
        out.add_patch(vertex_of(e.surface, e.triangle[0]), vertex_of(e.surface, e.triangle[1]),
                      vertex_of(e.surface, e.triangle[2]), {e.surface, e.rho, e.emission});
    out.set_radiosity(p, e.radiosity);
  }
  average_vertex_radiosity(out);
  if (stats) {
    stats->top_elements = h.top_count();
    stats->elements = h.elements().size();
    stats->leaves = leaves.size();
    stats->links = h.link_count();
    stats->rays = h.rays();
    stats->passes = passes;
    stats->iterations = iterations;
    stats->residual = residual;
    stats->link_bytes = sizeof(Link);
    stats->element_bytes = sizeof(Element);
    stats->refine_seconds = refine_seconds;
    stats->sweep_seconds = sweep_seconds;
  }
  return out;
}

}  // namespace rad
