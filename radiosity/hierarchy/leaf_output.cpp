#include "radiosity/hierarchy/leaf_output.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <optional>
#include <span>
#include <utility>

#include "parallel/buckets.h"
#include "parallel/threading.h"
#include "parallel/trace.h"
#include "radiosity/shading.h"
#include "radiosity/snapped_index.h"

namespace rad::hierarchy_detail {

namespace {

// Where each vertex's radiosity is gathered: on each leaf around it, a
// hundredth of the way to the centroid of the leaf's first patch there,
// so off the edges that creases and contact edges share with other
// surfaces (a ray from the edge itself would graze them). The vertex's
// value is the mean of these weighted by the angle the leaf's patches
// make at the vertex: where a shadow's outline starts at a vertex (the
// corner of a block on the floor) the radiosity there depends on the
// direction it is approached from, and one leaf's value was up to 78%
// off at points 3 mm away.
constexpr double kVertexSpread = 0.1;
struct VertexPoints {
  OverwrittenVector<GatherPoint> points;
  OverwrittenVector<Vec3> vertex;    // per point: where its vertex is
  OverwrittenVector<double> weight;  // per point
  std::vector<std::size_t> start;    // vertex v's points: [start[v], start[v + 1])
};

double corner_angle(const mesh::PatchSoup& m, mesh::PatchId p, mesh::VertexId v) {
  const std::array<mesh::VertexId, 3> c = m.corners(p);
  const int k = c[0] == v ? 0 : c[1] == v ? 1 : 2;
  const Vec3 x = m.position(v), a = m.position(c[(k + 1) % 3]) - x,
             b = m.position(c[(k + 2) % 3]) - x;
  return std::atan2(length(cross(a, b)), dot(a, b));
}

// Vertex v's points, appended to `out` (and its end to out.start).
void add_vertex_points(const mesh::PatchSoup& m, mesh::VertexId v,
                       const std::vector<std::uint32_t>& leaf_of_patch,
                       std::span<const std::uint32_t> element, Vec3 origin, VertexPoints& out) {
  std::vector<mesh::PatchId> around = m.patches_around(v);
  std::ranges::sort(around, [](mesh::PatchId a, mesh::PatchId b) { return a.index < b.index; });
  const Vec3 x = m.position(v);
  const std::size_t first = out.points.size();
  // Where the patches around agree (within kVertexSpread of the
  // brightest), one point on the one with the widest angle will do.
  std::vector<double> angles;  // each patch's at the vertex
  double lo = INFINITY, hi = 0;
  std::size_t wide = 0;
  for (mesh::PatchId p : around) {
    const double b = m.radiosity(p).max();
    angles.push_back(corner_angle(m, p, v));
    lo = std::min(lo, b);
    hi = std::max(hi, b);
    if (angles.back() > angles[wide]) wide = angles.size() - 1;
  }
  if (!around.empty() && hi - lo <= kVertexSpread * hi) {
    around.assign(1, around[wide]);
    angles.assign(1, angles[wide]);
  }
  for (std::size_t j = 0; j < around.size(); ++j) {
    const mesh::PatchId p = around[j];
    const std::uint32_t r = leaf_of_patch[p.index], leaf = element[r];
    const double angle = angles[j];
    std::size_t k = first;
    while (k < out.points.size() && out.points[k].leaf != leaf) ++k;
    if (k < out.points.size()) {
      out.weight[k] += angle;
      continue;
    }
    const Vec3 inside = x + (m.centroid(p) - x) * 0.01;
    out.points.push_back({.leaf = leaf, .position = inside - origin});
    out.vertex.push_back(x - origin);
    out.weight.push_back(angle);
  }
  out.start.push_back(out.points.size());
}

// Every vertex's points, in vertex order: by fixed chunks of vertices in
// parallel, joined in chunk order.
VertexPoints vertex_points(const mesh::PatchSoup& m,
                           const std::vector<std::uint32_t>& leaf_of_patch,
                           std::span<const std::uint32_t> element, Vec3 origin) {
  constexpr std::size_t kGrain = 1024;
  const std::size_t n = m.vertex_count();
  std::vector<VertexPoints> chunk((n + kGrain - 1) / kGrain);
  parallel::for_chunks(n, kGrain, [&](std::size_t begin, std::size_t end) {
    VertexPoints& part = chunk[begin / kGrain];
    part.start.assign(1, 0);
    for (std::size_t v = begin; v < end; ++v)
      add_vertex_points(m, {static_cast<std::uint32_t>(v)}, leaf_of_patch, element, origin, part);
  });
  // Joined in chunk order: each chunk's offset, then the copies in parallel
  // (the arrays' pages first touched there).
  std::vector<std::size_t> offset(chunk.size() + 1, 0);
  for (std::size_t c = 0; c < chunk.size(); ++c) offset[c + 1] = offset[c] + chunk[c].points.size();
  VertexPoints out;
  out.points.resize(offset.back());
  out.vertex.resize(offset.back());
  out.weight.resize(offset.back());
  out.start.resize(n + 1);
  out.start[0] = 0;
  parallel::for_each_index(chunk.size(), 1, [&](std::size_t c) {
    const VertexPoints& part = chunk[c];
    std::ranges::copy(part.points, out.points.begin() + static_cast<std::ptrdiff_t>(offset[c]));
    std::ranges::copy(part.vertex, out.vertex.begin() + static_cast<std::ptrdiff_t>(offset[c]));
    std::ranges::copy(part.weight, out.weight.begin() + static_cast<std::ptrdiff_t>(offset[c]));
    for (std::size_t k = 1; k < part.start.size(); ++k)
      out.start[c * kGrain + k] = offset[c] + part.start[k];
  });
  return out;
}

// The vertices' radiosity from their points'.
void set_vertex_radiosity(mesh::PatchSoup& m, const VertexPoints& points,
                          std::span<const Rgb> radiosity) {
  parallel::for_each_index(m.vertex_count(), 1024, [&](std::size_t v) {
    Rgb sum;
    double weight = 0;
    for (std::size_t k = points.start[v]; k < points.start[v + 1]; ++k) {
      sum = sum + radiosity[k] * points.weight[k];
      weight += points.weight[k];
    }
    m.set_vertex_radiosity({static_cast<std::uint32_t>(v)},
                           weight > 0 ? sum * (1 / weight) : Rgb{});
  });
}

// Points gathered once each across the rounds: by leaf and the position
// they stand for (a vertex's, whose point keeps the side it was first
// gathered on, 1% of the way to the centroid of a patch there, when a
// neighbour's split re-fans the patches around it), in the order of first
// use, each point's random stream the number gathered before it.
class PointGathers {
 public:
  PointGathers(Hierarchy& h, double scale) : h_(h), scale_(scale) {}
  // (The arrays made here are first touched in parallel: OverwrittenVector.)
  OverwrittenVector<Rgb> gather(std::span<const GatherPoint> points, std::span<const Vec3> at) {
    // The points gathered in earlier rounds found, the new ones numbered
    // in order of first use (ShardedSnappedIndex), in parallel.
    const ShardedSnappedIndex::Numbered slot = index_.number(points.size(), [&](std::size_t k) {
      return SnappedKey{points[k].leaf, snapped(at[k], scale_)};
    });
    OverwrittenVector<GatherPoint> missing(slot.first.size());
    parallel::for_each_index(missing.size(), 4096,
                             [&](std::size_t j) { missing[j] = points[slot.first[j]]; });
    const std::size_t before = values_.size();
    const OverwrittenVector<Rgb> got =
        h_.gather_points(missing, static_cast<std::uint32_t>(before));
    values_.resize(before + got.size());
    parallel::for_each_index(got.size(), 4096,
                             [&](std::size_t j) { values_[before + j] = got[j]; });
    OverwrittenVector<Rgb> out(points.size());
    parallel::for_each_index(points.size(), 4096,
                             [&](std::size_t k) { out[k] = values_[slot.number[k]]; });
    return out;
  }
  std::size_t gathered() const { return values_.size(); }

 private:
  Hierarchy& h_;
  double scale_;
  ShardedSnappedIndex index_;  // into values_
  OverwrittenVector<Rgb> values_;
};

// The output's leaves: the hierarchy's, and the parts of those the
// output's refinement split, each with its hierarchy leaf and, for a part,
// the radiosity gathered at its centre.
struct OutputLeaves {
  static constexpr std::uint32_t kNoGroup = 0xffffffffu;
  Leaves leaves;
  // These three are filled in parallel loops that write every entry (a
  // round's split): zeroed first on one thread, their fresh pages were
  // most of the Cornell box's 3.2 ms of serial time between output rounds
  // (issue 17).
  OverwrittenVector<std::uint32_t> element;
  OverwrittenVector<Rgb> centre;
  // A part's siblings (the four parts of one split) share a group, whose
  // target is the radiosity of the leaf (or part) they came from; a
  // hierarchy leaf has none.
  OverwrittenVector<std::uint32_t> group;
  std::vector<Rgb> target;
  bool part(std::size_t r) const { return group[r] != kNoGroup; }
};

// Per output leaf, its corners' vertex radiosity (the vertex of its
// patches nearest each corner: on a discontinuity, the copy on its side).
OverwrittenVector<std::array<Rgb, 3>> corner_radiosity(
    const mesh::PatchSoup& m, std::span<const Leaf> leaves,
    const std::vector<std::uint32_t>& leaf_of_patch, Vec3 origin) {
  // Each leaf's patches, in patch order (a counting sort by leaf), so that
  // the leaves can be taken in parallel.
  const parallel::Buckets by_leaf = parallel::bucket_by(
      m.patch_count(), leaves.size(), [&](std::size_t p) { return leaf_of_patch[p]; });
  OverwrittenVector<std::array<Rgb, 3>> corner(leaves.size());  // first touched below
  parallel::for_each_index(leaves.size(), 256, [&](std::size_t r) {
    corner[r] = {};
    std::array<double, 3> distance{INFINITY, INFINITY, INFINITY};
    for (std::size_t j = by_leaf.start[r]; j < by_leaf.start[r + 1]; ++j)
      for (mesh::VertexId v : m.corners({by_leaf.items[j]})) {
        const Vec3 x = m.position(v) - origin;
        for (int k = 0; k < 3; ++k) {
          const Vec3 d = x - leaves[r].triangle[k];
          if (dot(d, d) >= distance[k]) continue;
          distance[k] = dot(d, d);
          corner[r][k] = m.vertex_radiosity(v);
        }
      }
  });
  return corner;
}

// Per output leaf, how far the mean of its corners' radiosity (the linear
// interpolant's mean over it) is from its gathered radiosity (a part's:
// at its centre), as a fraction of its surface's area-weighted mean
// (largest channels). Emitters are left out: their emission dominates.
std::vector<double> interpolation_error(const OutputLeaves& out,
                                        std::span<const std::array<Rgb, 3>> corner,
                                        const std::vector<double>& leaf_area) {
  const Leaves& leaves = out.leaves;
  // Each surface's sums in leaf order.
  std::vector<double> weighted, area;
  for (std::size_t r = 0; r < leaves.size(); ++r) {
    const Leaf& leaf = leaves[r];
    if (leaf.surface >= weighted.size())
      weighted.resize(leaf.surface + 1, 0.0), area.resize(leaf.surface + 1, 0.0);
    weighted[leaf.surface] += leaf_area[r] * leaf.radiosity.max();
    area[leaf.surface] += leaf_area[r];
  }
  std::vector<double> error(leaves.size(), 0.0);
  parallel::for_each_index(leaves.size(), 4096, [&](std::size_t r) {
    const Leaf& leaf = leaves[r];
    const double mean = weighted[leaf.surface] / area[leaf.surface];
    if (leaf.emission.max() > 0 || !(mean > 0)) return;
    const double gathered = out.part(r) ? out.centre[r].max() : leaf.radiosity.max();
    const double interpolated = (corner[r][0].max() + corner[r][1].max() + corner[r][2].max()) / 3;
    error[r] = std::fabs(gathered - interpolated) / mean;
  });
  return error;
}

// Those over the tolerance, worst first (by area times the error squared,
// their part of the surface's mean square error), at most `room`.
std::vector<std::uint32_t> worst_leaves(const std::vector<double>& leaf_area,
                                        const std::vector<double>& error, double tolerance,
                                        std::size_t room) {
  std::vector<std::uint32_t> marked;
  for (std::uint32_t r = 0; r < error.size(); ++r)
    if (error[r] > tolerance) marked.push_back(r);
  // Each score once, in parallel (the sort compared them m log m times).
  std::vector<double> score(marked.size());
  parallel::for_each_index(marked.size(), 4096, [&](std::size_t k) {
    const std::uint32_t r = marked[k];
    score[k] = leaf_area[r] * error[r] * error[r];
  });
  // The `room` worst in order, ties by leaf: what a stable sort of them
  // all by score gives, cut to `room`, without sorting the rest (office3.mgf:
  // 23 ms of its output's serial time, issue 17).
  std::vector<std::uint32_t> order(marked.size());
  std::iota(order.begin(), order.end(), 0u);
  auto worse = [&](std::uint32_t a, std::uint32_t b) {
    return score[a] != score[b] ? score[a] > score[b] : a < b;
  };
  const auto kept = order.begin() + static_cast<std::ptrdiff_t>(std::min(order.size(), room));
  std::ranges::nth_element(order, kept, worse);
  order.erase(kept, order.end());
  std::ranges::sort(order, worse);
  for (std::uint32_t& k : order) k = marked[k];
  return order;
}

// Each marked leaf in four (quartered, as the hierarchy splits), in place,
// each part's centre gathered.
OutputLeaves split_leaves(const OutputLeaves& in, const std::vector<std::uint32_t>& marked,
                          PointGathers& gathers) {
  const std::size_t n = in.leaves.size();
  std::vector<std::uint8_t> is_marked(n, 0);
  for (std::uint32_t r : marked) is_marked[r] = 1;
  // Each chunk's split leaves before it (a split leaf's four parts take its
  // place, its group the next target), then the chunks filled in parallel.
  constexpr std::size_t kGrain = 1024;
  const std::vector<std::size_t> splits_before = parallel::flag_offsets(is_marked, kGrain);
  const std::size_t splits = splits_before.back(), groups = in.target.size();
  OutputLeaves out{.leaves = Leaves(n + 3 * splits),
                   .element = OverwrittenVector<std::uint32_t>(n + 3 * splits),
                   .centre = OverwrittenVector<Rgb>(n + 3 * splits),
                   .group = OverwrittenVector<std::uint32_t>(n + 3 * splits),
                   .target = in.target};
  out.target.resize(groups + splits);
  OverwrittenVector<GatherPoint> centres(4 * splits);  // each entry written below
  OverwrittenVector<Vec3> at(4 * splits);
  OverwrittenVector<std::size_t> part_index(4 * splits);
  parallel::for_chunks(n, kGrain, [&](std::size_t begin, std::size_t end) {
    std::size_t split = splits_before[begin / kGrain];
    for (std::size_t r = begin; r < end; ++r) {
      const std::size_t slot = r + 3 * split;
      if (!is_marked[r]) {
        out.leaves[slot] = in.leaves[r];
        out.element[slot] = in.element[r];
        out.centre[slot] = in.centre[r];
        out.group[slot] = in.group[r];
        continue;
      }
      const auto group = static_cast<std::uint32_t>(groups + split);
      out.target[group] = in.leaves[r].radiosity;
      const std::array<Quarter, 4> quarters =
          quartered(in.leaves[r].triangle, in.leaves[r].discontinuities);
      for (std::size_t q = 0; q < 4; ++q) {
        Leaf& part = out.leaves[slot + q];
        part = in.leaves[r];
        part.triangle = quarters[q].triangle;
        part.discontinuities = quarters[q].discontinuities;
        part.centroid = (part.triangle[0] + part.triangle[1] + part.triangle[2]) / 3.0;
        centres[4 * split + q] = {.leaf = in.element[r], .position = part.centroid};
        at[4 * split + q] = part.centroid;
        part_index[4 * split + q] = slot + q;
        out.element[slot + q] = in.element[r];
        out.centre[slot + q] = {};
        out.group[slot + q] = group;
      }
      ++split;
    }
  });
  const OverwrittenVector<Rgb> values = gathers.gather(centres, at);
  for (std::size_t k = 0; k < values.size(); ++k) {
    out.centre[part_index[k]] = values[k];
    out.leaves[part_index[k]].radiosity = values[k];  // until its corners are gathered
  }
  return out;
}

// The parts' radiosity (their patches' flat value): each one's area mean
// by the rule exact for quadratics, (sum of the corners) / 12 + 3/4 of the
// centre's, scaled so that the four of a split keep the mean of what they
// came from (a leaf's is the mean the final gather took over it, and the
// rule alone lost a tenth of the spots above corridor.mgf's lamps, where
// no quadratic fits). Where one of the four was split again, the others
// keep their value and its parts keep its.
void set_part_radiosity(OutputLeaves& out, std::span<const std::array<Rgb, 3>> corner) {
  // Each group's parts in leaf order (a counting sort by group, the
  // hierarchy's leaves in a bucket of their own), the groups in parallel,
  // each sum added in the order one pass over the leaves adds it (on one
  // thread, with its three arrays zeroed there, it was serial time of
  // every output round, issue 17).
  const std::size_t groups = out.target.size();
  const parallel::Buckets by_group = parallel::bucket_by(
      out.leaves.size(), groups + 1,
      [&](std::size_t r) { return out.part(r) ? std::size_t{out.group[r]} : groups; });
  parallel::for_each_index(groups, 256, [&](std::size_t g) {
    if (by_group.size(g) != 4) return;
    const std::uint32_t* const parts = by_group.items.data() + by_group.start[g];
    std::array<Rgb, 4> rule;
    Rgb sum;
    for (std::size_t k = 0; k < 4; ++k) {
      const std::uint32_t r = parts[k];
      rule[k] = (corner[r][0] + corner[r][1] + corner[r][2]) * (1.0 / 12) + out.centre[r] * 0.75;
      sum = sum + rule[k];
    }
    const Rgb& target = out.target[g];
    for (std::size_t k = 0; k < 4; ++k) {
      Rgb value;
      for (int ch = 0; ch < 3; ++ch)
        value[ch] = sum[ch] > 0 ? rule[k][ch] * 4 * target[ch] / sum[ch] : target[ch];
      out.leaves[parts[k]].radiosity = value;
    }
  });
}

// One round of the output: the current leaves meshed (split at the
// discontinuities), their vertices gathered, the parts' flat values set
// from their corners; and the leaves to split next (none after the last
// round or past the budget). Its scratch (the points, the corners) is gone
// by the time the caller splits.
struct OutputRound {
  mesh::PatchSoup mesh;
  std::vector<std::uint32_t> marked;
};

OutputRound output_round(OutputLeaves& current, PointGathers& gathers, Vec3 origin, double scale,
                         const std::vector<std::string>& surface_names, bool refine,
                         double tolerance, std::size_t room) {
  std::vector<std::uint32_t> leaf_of_patch;
  std::optional<parallel::TraceSpan> step(std::in_place, "output: conforming mesh, split");
  OutputRound round{.mesh = mesh::split_at_discontinuities(conforming_leaf_soup(
                        current.leaves, origin, scale, surface_names, &leaf_of_patch))};
  mesh::PatchSoup& out = round.mesh;
  out.index_rings();
  step.emplace("output: vertex points");
  const VertexPoints points = vertex_points(out, leaf_of_patch, current.element, origin);
  step.emplace("output: vertices gathered");
  set_vertex_radiosity(out, points, gathers.gather(points.points, points.vertex));
  step.emplace("output: corners, marks");
  const auto corner = corner_radiosity(out, current.leaves, leaf_of_patch, origin);
  set_part_radiosity(current, corner);
  parallel::for_each_index(out.patch_count(), 4096, [&](std::size_t p) {
    out.set_radiosity({static_cast<std::uint32_t>(p)}, current.leaves[leaf_of_patch[p]].radiosity);
  });
  if (refine) {
    // The leaves' areas in parallel, for both.
    std::vector<double> area(current.leaves.size());
    parallel::for_each_index(area.size(), 4096, [&](std::size_t r) {
      area[r] = triangle_area(current.leaves[r].triangle);
    });
    round.marked = worst_leaves(area, interpolation_error(current, corner, area), tolerance, room);
  }
  return round;
}

}  // namespace

mesh::PatchMesh leaf_output(Hierarchy& h, Leaves leaves, std::vector<std::uint32_t> element,
                            Vec3 origin, double scale,
                            const std::vector<std::string>& surface_names,
                            const LeafOutputOptions& options, LeafOutputStats* stats) {
  // The last step of the trace's: the end, its scratch freed (the point
  // cache's map: 2 ms on the Cornell box), declared first to end last.
  std::optional<parallel::TraceSpan> last_step;
  PointGathers gathers(h, scale);
  const std::size_t base = options.growth_base > 0 ? options.growth_base : leaves.size();
  const std::size_t budget =
      static_cast<std::size_t>(options.max_growth * static_cast<double>(base));
  const std::size_t n = leaves.size();
  OutputLeaves current{.leaves = std::move(leaves),
                       .element = OverwrittenVector<std::uint32_t>(n),
                       .centre = OverwrittenVector<Rgb>(n),
                       .group = OverwrittenVector<std::uint32_t>(n)};
  parallel::for_each_index(n, 4096, [&](std::size_t r) {
    current.element[r] = element[r];
    current.centre[r] = {};
    current.group[r] = OutputLeaves::kNoGroup;
  });
  std::vector<std::uint32_t>().swap(element);
  std::size_t split = 0;
  for (int round = 0;; ++round) {
    // Each split makes four.
    const std::size_t room =
        budget > current.leaves.size() ? (budget - current.leaves.size()) / 3 : 0;
    OutputRound r = output_round(current, gathers, origin, scale, surface_names,
                                 round < options.refine_rounds, options.tolerance, room);
    if (r.marked.empty()) {
      last_step.emplace("output: vertices limited");
      limit_vertex_radiosity(r.mesh);
      last_step.emplace("output: OpenMesh mesh built, scratch freed");
      if (stats) *stats = {.split = split, .points = gathers.gathered()};
      return r.mesh.to_patch_mesh();
    }
    // The next round meshes the split leaves anew: this round's mesh freed
    // first (it and the split's two sets of leaves were the Cornell box's
    // peak).
    const parallel::TraceSpan step("output: leaves split, centres gathered");
    r.mesh = mesh::PatchSoup();
    current = split_leaves(current, r.marked, gathers);
    split += r.marked.size();
  }
}

}  // namespace rad::hierarchy_detail
