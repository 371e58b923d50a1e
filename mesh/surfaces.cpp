#include "mesh/surfaces.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <optional>
#include <span>
#include <unordered_map>

#include "parallel/buckets.h"
#include "parallel/huge_pages.h"
#include "parallel/sort.h"
#include "parallel/threading.h"
#include "parallel/trace.h"

namespace rad::mesh {

namespace {

// Union-find over polygon indices.
struct DisjointSets {
  std::vector<std::uint32_t> parent;
  explicit DisjointSets(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
  std::uint32_t find(std::uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(std::uint32_t a, std::uint32_t b) { parent[find(a)] = find(b); }
};

struct PlaneOf {
  Vec3 n;
  double d;
};

// Undirected edges by their ends, the vertices matched on a grid of 1e-9 of
// the scene's size.
struct EdgeKeys {
  using Key = std::array<long long, 6>;
  Vec3 center;
  double unit;
  explicit EdgeKeys(const Scene& scene)
      : center(scene.bounds().center()), unit(std::max(scene.bounds().diagonal(), 1e-300) * 1e-9) {}
  Key operator()(Vec3 a, Vec3 b) const {
    auto grid = [&](Vec3 p) {
      const Vec3 q = (p - center) / unit;
      return std::array<long long, 3>{std::llround(q.x), std::llround(q.y), std::llround(q.z)};
    };
    auto ka = grid(a), kb = grid(b);
    if (kb < ka) std::swap(ka, kb);
    return {ka[0], ka[1], ka[2], kb[0], kb[1], kb[2]};
  }
};

// Every polygon's edges in polygon order, edge k of polygon p made by
// make(p, a, b) from its ends: by chunks of polygons in parallel, each from
// its offset (one push each on one thread was office3.mgf's 27 ms, twice,
// issue 17).
template <class T, class Make>
OverwrittenVector<T> polygon_edges(const Scene& scene, Make make) {
  constexpr std::size_t kGrain = 1024;
  const std::size_t n = scene.polygons.size();
  const std::vector<std::size_t> before =
      parallel::chunk_offsets(n, kGrain, [&](std::size_t begin, std::size_t end) {
        std::size_t count = 0;
        for (std::size_t p = begin; p < end; ++p) count += scene.polygons[p].vertices.size();
        return count;
      });
  OverwrittenVector<T> out(before.back());  // each assigned below
  parallel::for_chunks(n, kGrain, [&](std::size_t begin, std::size_t end) {
    std::size_t at = before[begin / kGrain];
    for (std::size_t p = begin; p < end; ++p) {
      const auto& vs = scene.polygons[p].vertices;
      for (std::size_t k = 0; k < vs.size(); ++k)
        out[at++] = make(static_cast<std::uint32_t>(p), vs[k], vs[(k + 1) % vs.size()]);
    }
  });
  return out;
}

// An edge and a polygon on it, ordered by the edge first; and an edge of
// a surface, by the surface first.
struct PolygonEdge {
  EdgeKeys::Key key;
  std::uint32_t polygon;
  auto operator<=>(const PolygonEdge&) const = default;
};
struct SurfaceEdge {
  std::uint32_t surface;
  EdgeKeys::Key key;
  auto operator<=>(const SurfaceEdge&) const = default;
};

// An edge of a polygon on another surface (a contact candidate).
struct Candidate {
  std::uint32_t surface, polygon, edge;
};

// The candidates (each chunk's, in chunk order) as segments per surface, in
// that order: joined in parallel, each chunk's from its offset (one push per
// candidate on one thread was office3.mgf's 66 ms, issue 17), then each
// surface's appended in parallel (in order on one thread: 0.22 s).
std::vector<std::vector<std::array<Vec3, 2>>> segments_by_surface(
    const Scene& scene, std::vector<std::vector<Candidate>>& got, std::uint32_t surface_count) {
  std::vector<std::size_t> offset(got.size() + 1, 0);
  for (std::size_t w = 0; w < got.size(); ++w) offset[w + 1] = offset[w] + got[w].size();
  OverwrittenVector<Candidate> taken(offset.back());  // each assigned below
  parallel::for_each_index(got.size(), 1, [&](std::size_t w) {
    std::ranges::copy(got[w], taken.begin() + static_cast<std::ptrdiff_t>(offset[w]));
    std::vector<Candidate>().swap(got[w]);
  });
  const parallel::Buckets by_surface = parallel::bucket_by(
      taken.size(), surface_count, [&](std::size_t i) { return taken[i].surface; });
  std::vector<std::vector<std::array<Vec3, 2>>> segments(surface_count);
  parallel::for_each_index(surface_count, 64, [&](std::size_t surface) {
    segments[surface].reserve(by_surface.start[surface + 1] - by_surface.start[surface]);
    for (std::size_t j = by_surface.start[surface]; j < by_surface.start[surface + 1]; ++j) {
      const Candidate& c = taken[by_surface.items[j]];
      const auto& vs = scene.polygons[c.polygon].vertices;
      segments[surface].push_back({vs[c.edge], vs[(c.edge + 1) % vs.size()]});
    }
  });
  return segments;
}

}  // namespace

std::vector<std::uint32_t> group_surfaces(const Scene& scene) {
  const std::size_t count = scene.polygons.size();
  const double scale = std::max(scene.bounds().diagonal(), 1e-300);
  const Vec3 center = scene.bounds().center();
  std::vector<PlaneOf> planes(count);
  for (std::size_t i = 0; i < count; ++i) {
    const auto& vs = scene.polygons[i].vertices;
    const Vec3 n = normalize(newell_vector(vs));
    Vec3 mean{};
    for (Vec3 v : vs) mean += v - center;
    planes[i] = {n, dot(n, mean / static_cast<double>(vs.size()))};
  }
  // The polygons on each edge, by the edges' keys and then by polygon (a
  // sorted array: what an ordered map of lists gave, without its nodes).
  const EdgeKeys keys(scene);
  OverwrittenVector<PolygonEdge> edges =
      polygon_edges<PolygonEdge>(scene, [&](std::uint32_t p, Vec3 a, Vec3 b) {
        return PolygonEdge{keys(a, b), p};
      });
  parallel::sort(edges);
  auto same_surface = [&](std::uint32_t p, std::uint32_t q) {
    return scene.polygons[p].material == scene.polygons[q].material &&
           dot(planes[p].n, planes[q].n) >= 1.0 - 1e-6 &&
           std::fabs(planes[p].d - planes[q].d) <= 1e-6 * scale;
  };
  // Each polygon on an edge joins the first representative it matches, so
  // the work is (polygons on the edge) x (surfaces through it), not their
  // square: a file with a million copies of one face stays linear. Past
  // kMaxSurfacesPerEdge distinct planes (a hostile fan) polygons stay apart.
  constexpr std::size_t kMaxSurfacesPerEdge = 64;
  DisjointSets sets(count);
  std::vector<std::uint32_t> representatives;
  for (std::size_t e = 0; e < edges.size(); ++e) {
    if (e == 0 || edges[e].key != edges[e - 1].key) representatives.clear();
    const std::uint32_t p = edges[e].polygon;
    const auto match = std::find_if(representatives.begin(), representatives.end(),
                                    [&](std::uint32_t r) { return same_surface(r, p); });
    if (match != representatives.end())
      sets.unite(*match, p);
    else if (representatives.size() < kMaxSurfacesPerEdge)
      representatives.push_back(p);
  }
  std::vector<std::uint32_t> surface(count);
  std::unordered_map<std::uint32_t, std::uint32_t> ids;
  for (std::uint32_t i = 0; i < count; ++i) {
    auto [it, inserted] = ids.try_emplace(sets.find(i), static_cast<std::uint32_t>(ids.size()));
    surface[i] = it->second;
  }
  return surface;
}

// Surfaces by the cells of a grid over the scene's box that their own
// boxes, padded by `reach` (under a cell), touch; each cell's surfaces
// largest first (ties by number), for the contact search's cap. Made as
// (cell, surface) entries in parallel, grouped by cell (bucket_by) and
// each cell's list sorted: a std::map of cells, one surface at a time,
// was 3.4 ms of the Cornell box's serial mesh stage (issue 17); a sort of
// all the entries took office3.mgf's 251,104 from 22 to 39 ms. The grid is
// 32^3 from 512 surfaces on, 4 cbrt(surfaces) cells a side below: a cell
// only lists candidates (each is tested against the edge's point), so the
// lists' first matches are the same for any grid, and the Cornell box's 16
// surfaces in 36^3 cells faulted in 1.1 MB of bucket arrays on one thread
// (2-3 ms of its serial mesh stage).
class SurfaceGrid {
 public:
  SurfaceGrid(const Box3& bounds, const std::vector<Box3>& boxes, double reach,
              const std::vector<double>& size)
      : cells_a_side_(std::clamp<long long>(
            static_cast<long long>(std::ceil(4 * std::cbrt(static_cast<double>(boxes.size())))), 4,
            kMaxCells)),
        side_(cells_a_side_ + 4),
        lo_(bounds.lo),
        cell_(std::max(bounds.diagonal(), 1e-300) / static_cast<double>(cells_a_side_)) {
    const auto cell_count = static_cast<std::size_t>(side_ * side_ * side_);
    const std::size_t n = boxes.size();
    const Vec3 pad{reach, reach, reach};
    std::vector<std::array<long long, 6>> range(n);  // each surface's cells, lo and hi
    parallel::for_each_index(n, 64, [&](std::size_t s) {
      const auto a = cell_of(boxes[s].lo - pad), b = cell_of(boxes[s].hi + pad);
      range[s] = {a[0], a[1], a[2], b[0], b[1], b[2]};
    });
    std::vector<std::size_t> at(n + 1, 0);
    for (std::size_t s = 0; s < n; ++s) {
      const auto& r = range[s];
      at[s + 1] = at[s] + static_cast<std::size_t>((r[3] - r[0] + 1) * (r[4] - r[1] + 1) *
                                                   (r[5] - r[2] + 1));
    }
    OverwrittenVector<Entry> entries(at[n]);  // in surface order
    parallel::for_each_index(n, 16, [&](std::size_t s) {
      const auto& r = range[s];
      std::size_t k = at[s];
      for (long long x = r[0]; x <= r[3]; ++x)
        for (long long y = r[1]; y <= r[4]; ++y)
          for (long long z = r[2]; z <= r[5]; ++z)
            entries[k++] = {key({x, y, z}), static_cast<std::uint32_t>(s)};
    });
    // By cell, each cell's entries in surface order, then largest first
    // (a stable sort keeps the numbers' order among equal sizes).
    cells_ = parallel::bucket_by(entries.size(), cell_count,
                                 [&](std::size_t k) { return entries[k].key; });
    parallel::for_each_index(cell_count, 64, [&](std::size_t c) {
      const auto first = cells_.items.begin() + static_cast<std::ptrdiff_t>(cells_.start[c]),
                 last = cells_.items.begin() + static_cast<std::ptrdiff_t>(cells_.start[c + 1]);
      for (auto it = first; it != last; ++it) *it = entries[*it].surface;
      std::stable_sort(first, last,
                       [&](std::uint32_t a, std::uint32_t b) { return size[a] > size[b]; });
    });
  }

  // The surfaces listed at p's cell.
  std::span<const std::uint32_t> at(Vec3 p) const {
    const std::uint32_t c = key(cell_of(p));
    return {cells_.items.data() + cells_.start[c], cells_.size(c)};
  }

 private:
  struct Entry {
    std::uint32_t key, surface;
  };
  // Cells -1 to cells_a_side_ along each axis hold every padded box; one
  // more on each side is room for rounding.
  static constexpr long long kMaxCells = 32;

  std::array<long long, 3> cell_of(Vec3 p) const {
    std::array<long long, 3> c;
    for (int k = 0; k < 3; ++k)
      c[k] = std::clamp(static_cast<long long>(std::floor((p[k] - lo_[k]) / cell_)), -2LL,
                        cells_a_side_ + 1);
    return c;
  }
  std::uint32_t key(std::array<long long, 3> c) const {
    return static_cast<std::uint32_t>(((c[0] + 2) * side_ + c[1] + 2) * side_ + c[2] + 2);
  }

  long long cells_a_side_, side_;
  Vec3 lo_;
  double cell_;
  parallel::Buckets cells_;  // each cell's surfaces, by key
};

// Edges of other surfaces' polygons that lie in a surface's plane, where
// they touch it (a block standing on the floor, a picture on a wall): the
// discontinuities of radiosity itself (D0, Heckbert 1992; Lischinski,
// Tampieri & Greenberg 1992). Meshing along them keeps a patch from
// straddling a lit floor and the dark footprint, an average that no
// refinement of the straddling patches removes. Returns them per surface,
// in 3D, found through a grid of surfaces' boxes (no surface x edge loop).
std::vector<std::vector<std::array<Vec3, 2>>> contact_segments(
    const Scene& scene, const std::vector<std::uint32_t>& surface_of, std::uint32_t surface_count) {
  std::optional<parallel::TraceSpan> step(std::in_place, "contact edges: surfaces' boxes, grid");
  const Box3 bounds = scene.bounds();
  const double diagonal = std::max(bounds.diagonal(), 1e-300);
  const double tol = 1e-3 * diagonal;
  // A polygon hung parallel just in front of a surface (a lamp 1 cm under
  // a ceiling, a picture off a wall) covers a pocket whose light differs
  // from the open surface's by orders; its outline goes onto the surface
  // too, out to a gap of kNearGap of its size (at most diagonal / 64).
  // Elements across that outline averaged a lamp's cavity (60 times the
  // room) with the open ceiling and lit the whole room 5-9% too bright.
  // An eighth, not a sixteenth: a long strip's size (the square root of
  // half its area) understates how much of the surface over it it hides
  // (the classroom's housings: 8 cm by 1.4 m, 2 cm under the ceiling,
  // whose size 0.24 m allowed 1.5 cm).
  constexpr double kNearGap = 1.0 / 8, kParallel = 0.99;
  const double max_gap = diagonal / 64, reach = std::max(tol, max_gap);
  // Each surface's box, area vector (summed over its polygons in order) and
  // a point of its last polygon, surfaces in parallel (one pass over the
  // polygons on one thread was 6.3 ms of office3.mgf's serial time).
  std::vector<Box3> boxes(surface_count);
  std::vector<Vec3> normals(surface_count);
  std::vector<Vec3> points(surface_count);
  std::vector<double> size(surface_count);  // twice the area
  const parallel::Buckets polygons_of = parallel::bucket_by(
      surface_of.size(), surface_count, [&](std::size_t p) { return surface_of[p]; });
  parallel::for_each_index(surface_count, 64, [&](std::size_t s) {
    for (std::size_t k = polygons_of.start[s]; k < polygons_of.start[s + 1]; ++k) {
      const auto& vs = scene.polygons[polygons_of.items[k]].vertices;
      for (Vec3 v : vs) boxes[s].extend(v);
      normals[s] += newell_vector(vs);
      points[s] = vs.front();
    }
    size[s] = length(normals[s]);
    normals[s] = normalize(normals[s]);
  });
  const SurfaceGrid grid(bounds, boxes, reach, size);
  // Within tol of surface s's plane on either side, or in front of it by
  // up to `gap`; and within its box, padded as far.
  auto within = [&](std::uint32_t s, Vec3 p, double gap) {
    const double pad = std::max(tol, gap);
    for (int k = 0; k < 3; ++k)
      if (p[k] < boxes[s].lo[k] - pad || p[k] > boxes[s].hi[k] + pad) return false;
    const double height = dot(p - points[s], normals[s]);
    return std::fabs(height) <= tol || (height > 0 && height <= gap);
  };
  // An edge two polygons of its surface share lies inside that surface
  // (a triangulated floor's diagonal): the light does not jump there.
  step.emplace("contact edges: edges sorted by surface");
  const EdgeKeys keys(scene);
  OverwrittenVector<SurfaceEdge> surface_edges =
      polygon_edges<SurfaceEdge>(scene, [&](std::uint32_t p, Vec3 a, Vec3 b) {
        return SurfaceEdge{surface_of[p], keys(a, b)};
      });
  parallel::sort(surface_edges);
  auto inner = [&](std::uint32_t surface, Vec3 a, Vec3 b) {
    const auto range = std::equal_range(surface_edges.begin(), surface_edges.end(),
                                        SurfaceEdge{surface, keys(a, b)});
    return range.second - range.first > 1;
  };
  // An edge lies on the few surfaces it touches (Cornell 57 candidates for
  // 64 edges, corridor 12,388 for 3,804), and goes onto at most
  // kSurfacesPerEdge of them: the largest (ties by number), in surface
  // order. Coplanar surfaces whose boxes overlap make quadratically many
  // (20,000 nested squares, each edge on every larger one; soda.mgf's 133
  // million for 404,212 edges, 6 GB), and so do small objects crowded
  // within tol of each other (office3.mgf's books and desk things: 5.2 M
  // for 95 k edges). A cap of 16 per edge on average, on the total, had
  // kept the first third of office3's polygons and left the rest without
  // any, the carpet's edge at the walls' feet among them (its smooth
  // local RMS 4.14% -> 2.19%); this one bounds the total as well.
  constexpr std::size_t kSurfacesPerEdge = 16;
  // Polygon p's edges' candidates, in edge order, each handed to take().
  auto candidates = [&](std::uint32_t p, auto&& take) {
    const auto& vs = scene.polygons[p].vertices;
    const Vec3 area_vector = newell_vector(vs);
    const Vec3 normal = normalize(area_vector);
    const double near_gap = std::min(max_gap, kNearGap * std::sqrt(length(area_vector) / 2));
    thread_local std::vector<std::uint32_t> on;  // the edge's surfaces
    for (std::size_t k = 0; k < vs.size(); ++k) {
      const Vec3 a = vs[k], b = vs[(k + 1) % vs.size()];
      if (inner(surface_of[p], a, b)) continue;
      // The cell lists its surfaces largest first: the first 16 found are
      // the largest, and the scan stops there (hosp.mgf's search scanned
      // 3.0 s to the end of its cells, 0.5 s where the old cap stopped it).
      on.clear();
      for (std::uint32_t s : grid.at((a + b) * 0.5)) {
        const double gap = std::fabs(dot(normal, normals[s])) > kParallel ? near_gap : 0.0;
        if (s == surface_of[p] || !within(s, a, gap) || !within(s, b, gap)) continue;
        on.push_back(s);
        if (on.size() == kSurfacesPerEdge) break;
      }
      std::ranges::sort(on);
      for (std::uint32_t s : on) take(Candidate{s, p, static_cast<std::uint32_t>(k)});
    }
  };
  // By chunks of polygons in parallel, joined in polygon order.
  constexpr std::size_t kGrain = 32;
  const std::size_t polygons = surface_of.size();
  std::vector<std::vector<Candidate>> got((polygons + kGrain - 1) / kGrain);
  step.emplace("contact edges: candidates joined");
  parallel::for_chunks(polygons, kGrain, [&](std::size_t begin, std::size_t end) {
    std::vector<Candidate>& out = got[begin / kGrain];
    for (std::size_t p = begin; p < end; ++p)
      candidates(static_cast<std::uint32_t>(p), [&](const Candidate& c) { out.push_back(c); });
  });
  return segments_by_surface(scene, got, surface_count);
}

}  // namespace rad::mesh
