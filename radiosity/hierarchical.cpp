#include "radiosity/hierarchical.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <functional>
#include <map>
#include <numbers>
#include <numeric>
#include <stdexcept>
#include <string>

#include <unistd.h>

#include "mesh/input_error.h"
#include "mesh/mesher.h"
#include "parallel/threading.h"
#include "radiosity/adaptive.h"
#include "radiosity/form_factor.h"
#include "radiosity/huge_pages.h"
#include "radiosity/leaf_mesh.h"
#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"
#include "radiosity/sampling.h"
#include "radiosity/scene_solver.h"
#include "radiosity/shading.h"
#include "radiosity/solver.h"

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
  Rgb gathered;   // sum over its links of F B this sweep (before reflection)
  // Variation-driven refinement (HierarchicalOptions::variation_passes):
  // the oracle's thresholds are divided by this, the largest emphasis of
  // any leaf under the element (children inherit their parent's).
  float focus = 1;
};

// Clusters (Smits, Arvo & Greenberg 1994; Sillion 1995): a bounding-volume
// hierarchy over the top elements, so that the first links join groups of
// polygons rather than every pair of them. Links from a cluster sample its
// members (MemberSamples). With HierarchicalOptions::cluster_receivers a
// cluster whose members lie in one plane also receives (they all see a
// source alike: the same normal, so the area mean factor the link samples
// is each member's far-field factor); links to any other cluster are
// opened (choose_cluster_split).
struct Cluster {
  Vec3 center;
  double radius = 0;  // of the bounding sphere around the box
  double area = 0;
  std::uint32_t begin = 0, end = 0;  // its top elements: order_[begin, end)
  std::int32_t first_child = -1;     // two sub-clusters; -1: its children are the elements
  std::int32_t second_child = -1;
  double brightest = 0;  // largest channel of any member's radiosity or emission
  double power = 0;      // sum of the members' areas times that channel
  std::int32_t parent = -1;
  bool planar = false;  // members in one plane, facing the same way
  Vec3 normal;          // of that plane, where planar
  double offset = 0;    // dot(normal, x) on that plane
  Rgb gathered;         // as a receiver: sum over its links of F B this sweep
};

// Link ends: an element index, or a cluster index with this bit set.
constexpr std::uint32_t kClusterBit = 0x80000000u;
bool is_cluster(std::uint32_t node) {
  return (node & kClusterBit) != 0;
}

using PairList = HugeVector<std::pair<std::uint32_t, std::uint32_t>>;

constexpr std::uint32_t kNoSamples = 0xffffffffu;
// An element link (no member samples) whose rays and second look all hit.
constexpr std::uint32_t kConfirmedHidden = 0xfffffffeu;
constexpr int kMaxClusterSamples = 8;
// The final gather's rays per partly visible element link and leaf, and
// its random stream (apart from the links' own). With 16 the penumbrae
// were mottled leaf by leaf (a visible fraction's noise sqrt(v(1-v)/n)
// is 12% there); 64 cost the Cornell box 8% more time.
constexpr int kFinalGatherRays = 64;
constexpr std::uint64_t kFinalGatherStream = 0x5bd1e995ULL;
// The second look at links whose rays all hit: its rays, its random
// stream, and the unoccluded power, in refinement thresholds, that earns
// it. Looking at every link that could be refined as partial (0.1 of the
// threshold) cost corridor.mgf 35% more time and made cube.mgf brighter
// than its reference at points on its objects (0.83% -> 1.04% RMS; not
// understood); at 10 both are as before and the Cornell box keeps the fix.
constexpr int kHiddenCheckRays = 16;
constexpr double kHiddenCheckPower = 10;
constexpr std::uint64_t kHiddenCheckStream = 0x27d4eb2fULL;
// Links that, unoccluded, add less than this share of a leaf's radiosity
// keep their own visibility (the noise of their few rays is a fraction of it).
constexpr double kFinalGatherShare = 0.01;
// Variation passes divide a marked leaf's thresholds by 4 (about a level
// of subdivision under BF refinement), down to a 1024th at most.
constexpr float kEmphasis = 4, kMaxFocus = 1024;

struct Link {
  std::uint32_t receiver, source;
  // Between elements the unoccluded factor, so that a link whose few rays
  // all hit still shows what it could carry; with a cluster end the
  // sampled estimate, visibility included. factor() is what it carries.
  float form_factor;
  float visibility;  // fraction of unblocked rays
  // From a source cluster: its sampled members (MemberSamples) or
  // kNoSamples; between elements kNoSamples or kConfirmedHidden.
  std::uint32_t samples = kNoSamples;
};

// The Monte Carlo terms of a cluster-source link: F_RS B_S is estimated as
// sum_k weight_k B(member_k), each member's own radiosity, so a bright
// member is not averaged with dark ones and a member facing away weighs 0.
struct MemberSamples {
  std::array<std::uint32_t, kMaxClusterSamples> member{};
  std::array<float, kMaxClusterSamples> weight{};
  int count = 0;
};

// What an element sends, for the oracle's bounds: the largest channel of
// its radiosity or emission (before the first sweep only emitters shine).
double brightness(const Element& e) {
  return std::max(e.radiosity.max(), e.emission.max());
}

bool is_cluster_link(const Link& l) {
  return is_cluster(l.receiver) || is_cluster(l.source);
}
double factor(const Link& l) {
  return is_cluster_link(l) ? l.form_factor : static_cast<double>(l.form_factor) * l.visibility;
}

class Hierarchy {
 public:
  Hierarchy(const PatchSet& top, const RayCaster& rays, const HierarchicalOptions& o)
      : rays_(rays), options_(o) {
    for (std::size_t i = 0; i < top.size(); ++i) {
      // A flat top element has no normal and divides by its zero area.
      const Vec3 n = top.normals[i];
      if (!(top.areas[i] > 0) || !std::isfinite(n.x + n.y + n.z)) continue;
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
  const HugeVector<Element>& elements() const { return elements_; }
  std::size_t link_count() const { return links_.size(); }
  std::uint64_t rays() const { return rays_cast_ + recheck_rays_.load(); }

  std::size_t cluster_count() const { return clusters_.size(); }

  // Initial links. With clusters, one self-link of the root cluster, which
  // the first refinement opens level by level where the oracle asks;
  // without, every pair of top elements that face each other (quadratic in
  // the number of input polygons).
  void link_top_level() {
    if (options_.clusters && top_count_ > 1) {
      order_.resize(top_count_);
      for (std::uint32_t i = 0; i < top_count_; ++i) order_[i] = i;
      // Emitters and reflectors in separate subtrees under the root: a
      // cluster's members are sampled by area, and a small lamp among walls
      // would seldom be drawn. (While clusters still sent their area-mean
      // radiosity, that mixing made the Cornell floor 14% too dark.)
      const auto emitters_end =
          std::stable_partition(order_.begin(), order_.end(),
                                [&](std::uint32_t i) { return elements_[i].emission.max() > 0; });
      build_cluster(0, static_cast<std::uint32_t>(top_count_),
                    static_cast<std::uint32_t>(emitters_end - order_.begin()));
      update_brightest();
      area_prefix_.assign(top_count_ + 1, 0.0);
      for (std::size_t k = 0; k < top_count_; ++k)
        area_prefix_[k + 1] = area_prefix_[k] + elements_[order_[k]].area;
      links_ = {{kClusterBit, kClusterBit, 0.0f, 1.0f, kNoSamples}};
      return;
    }
    PairList pairs;
    for (std::uint32_t i = 0; i < top_count_; ++i)
      for (std::uint32_t j = 0; j < top_count_; ++j)
        if (i != j && facing(i, j)) pairs.push_back({i, j});
    links_ = make_links(pairs);
  }

  // One refinement pass over all links with the current radiosities, in
  // rounds: decide every link's split in parallel, subdivide serially (in
  // link order, so element numbering is deterministic), create the child
  // links in parallel. Links that are kept stay where they are (no copy of
  // the whole set per round). Returns the number of links refined.
  std::size_t refine() {
    HugeVector<Link> current;
    std::size_t refined = 0;
    bool first_round = true;
    HugeVector<std::int8_t> split;
    PairList pairs;
    while (first_round || !current.empty()) {
      HugeVector<Link>& deciding = first_round ? links_ : current;
      split.assign(deciding.size(), 0);
      parallel::for_each_index(deciding.size(), 256, [&](std::size_t k) {
        split[k] = static_cast<std::int8_t>(choose_split(deciding[k]));
      });
      pairs.clear();
      std::size_t kept = first_round ? 0 : links_.size();
      for (std::size_t k = 0; k < deciding.size(); ++k) {
        const Link l = deciding[k];
        if (split[k] == 0) {
          if (first_round)
            links_[kept++] = l;
          else
            links_.push_back(l);
          continue;
        }
        ++refined;
        if (split[k] == 3) {  // a cluster's self-link: every ordered pair of its children
          const std::vector<std::uint32_t> children = children_of(l.receiver);
          for (std::uint32_t a : children)
            for (std::uint32_t b : children)
              if (a != b ? pair_may_exchange(a, b) : is_cluster(a)) pairs.push_back({a, b});
          continue;
        }
        const std::uint32_t parent = split[k] == 1 ? l.receiver : l.source;
        for (std::uint32_t child : children_of(parent)) {
          const std::uint32_t r = split[k] == 1 ? child : l.receiver,
                              s = split[k] == 1 ? l.source : child;
          if (pair_may_exchange(r, s)) pairs.push_back({r, s});
        }
      }
      if (first_round) links_.resize(kept);
      first_round = false;
      check_link_budget(current.capacity(), pairs.size());
      current = make_links(pairs);
    }
    group_by_receiver();
    // Drop the member samples of refined links once they are most of them.
    std::size_t live = 0;
    for (const Link& l : links_) live += is_cluster(l.source) && l.samples != kNoSamples ? 1 : 0;
    if (2 * live < samples_.size()) {
      HugeVector<MemberSamples> compact;
      compact.reserve(live);
      for (Link& l : links_) {
        if (!is_cluster(l.source) || l.samples == kNoSamples) continue;
        compact.push_back(samples_[l.samples]);
        l.samples = static_cast<std::uint32_t>(compact.size() - 1);
      }
      samples_.swap(compact);
    }
    return refined;
  }

  // Cluttered scenes (many small polygons filling a volume, such as
  // classroom.mgf's 208,826 triangles) open far more source clusters per
  // receiver than surfaces do; stop with a clear error before memory runs
  // out rather than be killed.
  void check_link_budget(std::size_t deciding, std::size_t new_pairs) const {
    const std::size_t budget = options_.max_link_bytes > 0
                                   ? options_.max_link_bytes
                                   : static_cast<std::size_t>(sysconf(_SC_PHYS_PAGES)) *
                                         static_cast<std::size_t>(sysconf(_SC_PAGESIZE)) * 2 / 5;
    // What is allocated (kept links, the counting sort's spare, the links
    // of this round, member samples) and what the new pairs will take
    // (their links, slots and samples, the pairs themselves), with room for
    // the arrays' doubling growth.
    const std::size_t bytes =
        (links_.capacity() + spare_links_.capacity() + deciding) * sizeof(Link) +
        samples_.capacity() * sizeof(MemberSamples) +
        2 * new_pairs *
            (sizeof(Link) + sizeof(std::pair<std::uint32_t, std::uint32_t>) +
             sizeof(std::uint32_t) + sizeof(MemberSamples));
    if (bytes > budget)
      throw InputError("--epsilon", "the hierarchy needs more than " +
                                        std::to_string(budget >> 20) + " MB of links (" +
                                        std::to_string(links_.size() + new_pairs) +
                                        " and growing; " + std::to_string(top_count_) +
                                        " top elements): raise --epsilon, or a coarser --max-edge");
  }

  // Links grouped by receiver for the parallel gather (a stable counting
  // sort: within a receiver, the order they were made in, a function of the
  // input alone), and each receiver's first link in receiver_start_.
  void group_by_receiver() {
    const std::size_t n = elements_.size(), receivers = n + clusters_.size();
    auto slot = [n](std::uint32_t r) { return is_cluster(r) ? n + (r & ~kClusterBit) : r; };
    receiver_start_.assign(receivers + 1, 0);
    for (const Link& l : links_) ++receiver_start_[slot(l.receiver) + 1];
    for (std::size_t i = 0; i < receivers; ++i) receiver_start_[i + 1] += receiver_start_[i];
    HugeVector<Link>& grouped = spare_links_;  // keeps its pages between passes
    grouped.resize(links_.size());
    std::vector<std::size_t> next(receiver_start_.begin(), receiver_start_.end() - 1);
    for (const Link& l : links_) grouped[next[slot(l.receiver)]++] = l;
    links_.swap(grouped);
  }

  // Gather over links, then push-pull; Jacobi over elements. Returns the
  // relative change of reflected power.
  double sweep() {
    // Receivers: the elements, then the (planar) clusters, grouped by
    // group_by_receiver.
    const std::vector<std::size_t>& start = receiver_start_;
    const std::size_t n = elements_.size();
    parallel::for_each_index(n + clusters_.size(), 64, [&](std::size_t i) {
      Rgb g;
      for (std::size_t k = start[i]; k < start[i + 1]; ++k) g = g + transfer(links_[k]);
      if (i < n)
        elements_[i].gathered = g;
      else
        clusters_[i - n].gathered = g;
    });
    const std::vector<Rgb> top_down = cluster_light_of_top_elements();
    double change = 0, power = 0;
    // In cluster order where there are clusters, so that the sums of change
    // and power are added in a fixed order either way.
    for (std::uint32_t k = 0; k < top_count_; ++k) {
      const std::uint32_t e = order_.empty() ? k : order_[k];
      push_pull(e, top_down.empty() ? Rgb{} : top_down[e], change, power);
    }
    update_brightest();
    return emitted_ > 0 ? change / std::max(power, emitted_) : 0;
  }

  // What the clusters gathered, reaching each top element through its
  // ancestors (parents come first: built depth first). Empty without
  // cluster receivers, where no cluster gathers.
  std::vector<Rgb> cluster_light_of_top_elements() const {
    if (!options_.cluster_receivers || clusters_.empty()) return {};
    std::vector<Rgb> down(clusters_.size());
    for (std::size_t c = 0; c < clusters_.size(); ++c)
      down[c] =
          clusters_[c].gathered +
          (clusters_[c].parent >= 0 ? down[static_cast<std::size_t>(clusters_[c].parent)] : Rgb{});
    std::vector<Rgb> top_down(top_count_);
    for (std::size_t c = 0; c < clusters_.size(); ++c)
      if (clusters_[c].first_child < 0)
        for (std::uint32_t k = clusters_[c].begin; k < clusters_[c].end; ++k)
          top_down[order_[k]] = down[c];
    return top_down;
  }

  // Largest channel of what R reflects of S's radiosity per unit factor.
  static double reflected_max(const Element& R, const Element& S) {
    double m = 0;
    for (int c = 0; c < 3; ++c) m = std::max(m, R.rho[c] * S.radiosity[c]);
    return m;
  }

  static bool partly_visible(const Link& l) {
    return !is_cluster(l.source) && l.visibility > 0 && l.visibility < 1;
  }

  // The final gather's sample points q_i = centroid + (corner_i - centroid)
  // / 2 (off the corners, which creases share with sources), and the
  // weights of the linear function through them at x, mu_i = 2 lambda_i -
  // 1/3 from x's barycentrics lambda (1 at q_i, 0 at the other two).
  static std::array<Vec3, 3> inner_points(const std::array<Vec3, 3>& t) {
    const Vec3 c = (t[0] + t[1] + t[2]) / 3.0;
    return {c + (t[0] - c) * 0.5, c + (t[1] - c) * 0.5, c + (t[2] - c) * 0.5};
  }
  static std::array<double, 3> inner_weights(const std::array<Vec3, 3>& t, Vec3 normal, Vec3 x) {
    const double twice_area = dot(cross(t[1] - t[0], t[2] - t[0]), normal);
    const double l1 = dot(cross(x - t[0], t[2] - t[0]), normal) / twice_area;
    const double l2 = dot(cross(t[1] - t[0], x - t[0]), normal) / twice_area;
    const double l0 = 1 - l1 - l2;
    return {2 * l0 - 1.0 / 3, 2 * l1 - 1.0 / 3, 2 * l2 - 1.0 / 3};
  }

  // Final gather (Lischinski, Tampieri & Greenberg 1993; Smits 1994): once
  // the sources' radiosities have converged, each leaf gathers again. The
  // solve hands every leaf under a link the receiver's mean factor,
  // piecewise constant at whatever level the oracle stopped (blotches where
  // neighbouring leaves hang from links at different levels). Here each
  // inner element's unoccluded links are evaluated at three inner points,
  // scaled to the link's mean (the linear interpolant's mean is the mean
  // of the three, so no link gains or loses power), and each leaf adds the
  // interpolants of its ancestors at its centroid (which is their mean over
  // the leaf). Measured on the Cornell box against the exact per-leaf
  // quadrature of every ancestor link: 3.07% against 3.09% RMS, 0.1 s
  // against 3.8 s. Partly visible links bright enough to show their noise
  // are gathered per leaf with the leaf's own rays. Returns the number of
  // links evaluated at inner points.
  std::uint64_t final_gather() {
    const std::vector<Rgb> top_down = cluster_light_of_top_elements();
    const std::size_t n = elements_.size();
    const std::vector<std::size_t>& start = receiver_start_;
    std::vector<std::array<Rgb, 3>> corner(n);
    std::vector<std::uint64_t> evaluated(n, 0);
    parallel::for_each_index(n, 16, [&](std::size_t e) {
      const Element& R = elements_[e];
      if (R.first_child < 0) return;
      const std::array<Vec3, 3> q = inner_points(R.triangle);
      std::array<Rgb, 3> g{};
      for (std::size_t i = start[e]; i < start[e + 1]; ++i) {
        const Link& l = links_[i];
        if (partly_visible(l)) continue;  // gathered per leaf with its own rays
        if (is_cluster(l.source)) {
          const Rgb t = transfer(l);
          for (auto& gk : g) gk = gk + t;
          continue;
        }
        if (factor(l) <= 0) continue;  // hidden: transfers nothing
        const Element& S = elements_[l.source];
        std::array<double, 3> c;
        for (int k = 0; k < 3; ++k) c[k] = point_triangle_form_factor(q[k], R.normal, S.triangle);
        const double mean = (c[0] + c[1] + c[2]) / 3;
        ++evaluated[e];
        for (int k = 0; k < 3; ++k) {
          const double f = mean > 0 ? c[k] * factor(l) / mean : factor(l);
          for (int ch = 0; ch < 3; ++ch) g[k][ch] += f * S.radiosity[ch];
        }
      }
      corner[e] = g;
    });
    const std::vector<std::uint32_t> leaf = leaves();
    std::vector<Rgb> radiosity(leaf.size());
    std::vector<std::uint64_t> leaf_rays(leaf.size(), 0);
    parallel::for_each_index(leaf.size(), 64, [&](std::size_t k) {
      const Element& L = elements_[leaf[k]];
      Rgb g;
      std::uint64_t rays = 0;
      // Partly visible links of the leaf and its ancestors, with the leaf's
      // own stratified rays: a link's few rays spread one visibility over
      // its receiver (jagged, noisy penumbrae).
      auto gather_partial = [&](std::uint32_t e, bool own) {
        for (std::size_t i = start[e]; i < start[e + 1]; ++i) {
          const Link& l = links_[i];
          if (!partly_visible(l)) {
            if (own) g = g + transfer(l);
            continue;
          }
          const Element& S = elements_[l.source];
          // The link's own unoccluded factor (its receiver's mean) decides,
          // as the leaf's would cost a quadrature for every faint link.
          if (!(l.form_factor * reflected_max(L, S) > kFinalGatherShare * L.radiosity.max())) {
            g = g + transfer(l);  // too faint for its noise to show
            continue;
          }
          const double unoccluded = unoccluded_factor(L, S);
          SampleStream rng(options_.seed ^ kFinalGatherStream, leaf[k], l.source + 1);
          const double f = unoccluded * visible_fraction(L, S, kFinalGatherRays, rng);
          rays += kFinalGatherRays;
          for (int ch = 0; ch < 3; ++ch) g[ch] += f * S.radiosity[ch];
        }
      };
      gather_partial(leaf[k], true);
      std::uint32_t top = leaf[k];
      for (std::int32_t e = L.parent; e >= 0; e = elements_[e].parent) {
        top = static_cast<std::uint32_t>(e);
        gather_partial(top, false);
        const Element& A = elements_[top];
        const std::array<double, 3> w = inner_weights(A.triangle, A.normal, L.centroid);
        for (int ch = 0; ch < 3; ++ch)
          g[ch] += std::max(0.0, w[0] * corner[top][0][ch] + w[1] * corner[top][1][ch] +
                                     w[2] * corner[top][2][ch]);
      }
      if (!top_down.empty()) g = g + top_down[top];
      for (int c = 0; c < 3; ++c) radiosity[k][c] = L.emission[c] + L.rho[c] * g[c];
      leaf_rays[k] = rays;
    });
    for (std::size_t k = 0; k < leaf.size(); ++k) {
      elements_[leaf[k]].radiosity = radiosity[k];
      rays_cast_ += leaf_rays[k];
    }
    return std::accumulate(evaluated.begin(), evaluated.end(), std::uint64_t{0});
  }

  // The oracle's thresholds, and the smallest element's area, divided by
  // `factor` more for every link that reaches this leaf: those of the leaf
  // and of its ancestors, which cover it. The next refine() splits them
  // down to it and leaves its neighbours' links as they are.
  void emphasize(std::uint32_t leaf, float factor) {
    const float f = std::min(kMaxFocus, elements_[leaf].focus * factor);
    for (std::int32_t e = static_cast<std::int32_t>(leaf); e >= 0; e = elements_[e].parent)
      elements_[e].focus = std::max(elements_[e].focus, f);
  }

  std::vector<std::uint32_t> leaves() const {
    std::vector<std::uint32_t> out;
    for (std::uint32_t i = 0; i < elements_.size(); ++i)
      if (elements_[i].first_child < 0) out.push_back(i);
    return out;
  }

 private:
  // Lengths below this are zero at the scene's scale (the same snap as the
  // facing test's), and unit normals this close are one direction.
  double length_tolerance() const { return 1e-9 * std::sqrt(total_area_); }
  static bool same_normal(Vec3 a, Vec3 b) { return dot(a, b) > 1 - 1e-9; }

  bool facing(std::uint32_t a, std::uint32_t b) const {
    const double tol = length_tolerance();
    const Element& p = elements_[a];
    const Element& q = elements_[b];
    return partly_in_front(p.normal, p.triangle[0], q.triangle, tol) &&
           partly_in_front(q.normal, q.triangle[0], p.triangle, tol);
  }

  // Median split of order_[begin, end) along the longest axis of the
  // centroids' box, down to at most four elements per cluster; or at
  // `split` where that lies inside the range.
  std::uint32_t build_cluster(std::uint32_t begin, std::uint32_t end, std::uint32_t split = 0) {
    const std::uint32_t index = static_cast<std::uint32_t>(clusters_.size());
    clusters_.emplace_back();
    Box3 box, centroids;
    double area = 0;
    for (std::uint32_t k = begin; k < end; ++k) {
      const Element& e = elements_[order_[k]];
      for (const Vec3& v : e.triangle) box.extend(v);
      centroids.extend(e.centroid);
      area += e.area;
    }
    Cluster c;
    c.center = box.center();
    c.radius = 0.5 * box.diagonal();
    c.area = area;
    c.begin = begin;
    c.end = end;
    const Element& first = elements_[order_[begin]];
    c.normal = first.normal;
    c.offset = dot(first.normal, first.centroid);
    c.planar = true;
    for (std::uint32_t k = begin; k < end && c.planar; ++k) {
      const Element& e = elements_[order_[k]];
      c.planar = same_normal(e.normal, c.normal);
      for (const Vec3& v : e.triangle)
        c.planar = c.planar && std::fabs(dot(c.normal, v) - c.offset) < length_tolerance();
    }
    clusters_[index] = c;
    std::uint32_t middle = split;
    if (!(split > begin && split < end)) {
      if (end - begin <= 4) return index;  // a leaf cluster: its children are the elements
      const Vec3 extent = centroids.hi - centroids.lo;
      const int axis =
          extent.x >= extent.y && extent.x >= extent.z ? 0 : (extent.y >= extent.z ? 1 : 2);
      middle = begin + (end - begin) / 2;
      // Ties broken by index: the tree is a function of the input alone.
      std::nth_element(order_.begin() + begin, order_.begin() + middle, order_.begin() + end,
                       [&](std::uint32_t a, std::uint32_t b) {
                         const double ca = elements_[a].centroid[axis],
                                      cb = elements_[b].centroid[axis];
                         return ca != cb ? ca < cb : a < b;
                       });
    }
    const std::uint32_t left = build_cluster(begin, middle);
    const std::uint32_t right = build_cluster(middle, end);
    clusters_[index].first_child = static_cast<std::int32_t>(left);
    clusters_[index].second_child = static_cast<std::int32_t>(right);
    clusters_[left].parent = clusters_[right].parent = static_cast<std::int32_t>(index);
    return index;
  }

  // What a link end opens into: an element's four children (subdividing it
  // on first use), a cluster's two sub-clusters or its elements.
  std::vector<std::uint32_t> children_of(std::uint32_t node) {
    std::vector<std::uint32_t> out;
    if (!is_cluster(node)) {
      subdivide(node);
      for (int c = 0; c < 4; ++c)
        out.push_back(static_cast<std::uint32_t>(elements_[node].first_child + c));
      return out;
    }
    const Cluster& c = clusters_[node & ~kClusterBit];
    if (c.first_child >= 0) {
      out.push_back(static_cast<std::uint32_t>(c.first_child) | kClusterBit);
      out.push_back(static_cast<std::uint32_t>(c.second_child) | kClusterBit);
    } else {
      for (std::uint32_t k = c.begin; k < c.end; ++k) out.push_back(order_[k]);
    }
    return out;
  }
  bool pair_may_exchange(std::uint32_t r, std::uint32_t s) const {
    if (is_cluster(r) && is_cluster(s)) {
      const Cluster& a = clusters_[r & ~kClusterBit];
      const Cluster& b = clusters_[s & ~kClusterBit];
      // Two pieces of one plane see nothing of each other.
      return !(a.planar && b.planar && same_normal(a.normal, b.normal) &&
               std::fabs(a.offset - b.offset) < length_tolerance());
    }
    if (is_cluster(r) || is_cluster(s)) return true;  // culled by the link's factor instead
    return r != s && facing(r, s);
  }

  double area_of(std::uint32_t node) const {
    return is_cluster(node) ? clusters_[node & ~kClusterBit].area : elements_[node].area;
  }
  Vec3 center_of(std::uint32_t node) const {
    return is_cluster(node) ? clusters_[node & ~kClusterBit].center : elements_[node].centroid;
  }
  double radius_of(std::uint32_t node) const {
    if (is_cluster(node)) return clusters_[node & ~kClusterBit].radius;
    const Element& e = elements_[node];
    double r = 0;
    for (const Vec3& v : e.triangle) r = std::max(r, length(v - e.centroid));
    return r;
  }
  // A point on the node's surfaces and the normal there; a cluster's member
  // is drawn by area from stratum `stratum` of `strata` equal parts of the
  // members' area (in cluster order, so spatially coherent): samples spread
  // over the whole cluster, and a shadow on part of it is seldom missed.
  Vec3 surface_point(std::uint32_t node, SampleStream& rng, Vec3& normal, std::uint32_t& element,
                     int stratum, int strata) const {
    element = node;
    if (is_cluster(node)) {
      const Cluster& c = clusters_[node & ~kClusterBit];
      const double t = (stratum + rng.next()) / strata;
      const double u = area_prefix_[c.begin] + t * (area_prefix_[c.end] - area_prefix_[c.begin]);
      const auto k =
          std::upper_bound(area_prefix_.begin() + c.begin + 1, area_prefix_.begin() + c.end, u) -
          area_prefix_.begin() - 1;
      element = order_[static_cast<std::size_t>(k)];
    }
    const Element& e = elements_[element];
    normal = e.normal;
    const double a = rng.next(), b = rng.next();
    return sample_triangle(e.triangle, a, b);
  }

  // Rays (samples) per link; a cluster receiver spreads what its samples
  // saw over all its members: twice the samples there, so a partial shadow
  // is seldom missed (and the link then refined as partly visible).
  int cluster_link_rays(bool to_cluster) const {
    return to_cluster ? kMaxClusterSamples
                      : std::clamp(options_.visibility_rays, 1, kMaxClusterSamples);
  }

  // Links for the pairs, in parallel; each a function of its pair only.
  HugeVector<Link> make_links(const PairList& pairs) {
    HugeVector<Link> links(pairs.size());
    // Member samples only for the pairs from a source cluster, in pair order.
    HugeVector<std::uint32_t> slot(pairs.size(), kNoSamples);
    std::size_t from_clusters = 0, to_clusters = 0;
    for (std::size_t k = 0; k < pairs.size(); ++k) {
      if (is_cluster(pairs[k].second)) slot[k] = static_cast<std::uint32_t>(from_clusters++);
      if (is_cluster(pairs[k].first)) ++to_clusters;
    }
    // Written in place at the end of samples_ (a slot whose samples all
    // missed stays unused until the next compaction).
    const std::size_t base = samples_.size();
    samples_.resize(base + from_clusters);
    parallel::for_each_index(pairs.size(), 64, [&](std::size_t k) {
      MemberSamples scratch;
      const bool sampled = slot[k] != kNoSamples;
      MemberSamples& members = sampled ? samples_[base + slot[k]] : scratch;
      links[k] = make_link(pairs[k].first, pairs[k].second, members);
      if (sampled && members.count > 0)
        links[k].samples = static_cast<std::uint32_t>(base + slot[k]);
    });
    const std::uint64_t rays = static_cast<std::uint64_t>(cluster_link_rays(false)),
                        receiver_rays = static_cast<std::uint64_t>(cluster_link_rays(true));
    rays_cast_ += (pairs.size() - to_clusters) * rays + to_clusters * receiver_rays;
    return links;
  }

  // A link with a cluster end: Monte Carlo estimate of the area-to-area
  // factor over the members, F_RS = A_S E[cos_r cos_s V / (pi r^2)] with one
  // point uniform (by area) on each end, at most 1. It needs no isotropic
  // cluster model (a wall's cluster facing the receiver would be four times
  // too dark as A / 4), and members facing away contribute nothing. Only
  // used for ends far apart for their size: choose_split opens near ones.
  Link make_cluster_link(std::uint32_t r, std::uint32_t s, MemberSamples& members) const {
    SampleStream rng(options_.seed, r, static_cast<std::uint64_t>(s) + 1);
    const int n = cluster_link_rays(is_cluster(r));
    double sum = 0;
    int facing_pairs = 0, open = 0;
    for (int k = 0; k < n; ++k) {
      Vec3 na, nb;
      std::uint32_t member = 0;
      // The source's strata in another order (5 is prime to 4 and 8), so
      // the pairs do not join like parts of the two ends.
      const Vec3 a = surface_point(r, rng, na, member, k, n);
      const Vec3 b = surface_point(s, rng, nb, member, (5 * k + 3) % n, n);
      const Vec3 d = b - a;
      const double r2 = dot(d, d);
      if (!(r2 > 0)) continue;
      const double inv = 1 / std::sqrt(r2);
      const double cos_a = dot(na, d) * inv, cos_b = -dot(nb, d) * inv;
      if (cos_a <= 0 || cos_b <= 0) continue;
      ++facing_pairs;
      if (rays_.occluded(a + na * rays_.offset(), b + nb * rays_.offset())) continue;
      ++open;
      const double term = cos_a * cos_b / (std::numbers::pi * r2);
      sum += term;
      if (is_cluster(s)) {
        members.member[members.count] = member;
        members.weight[members.count] = static_cast<float>(area_of(s) * term / n);
        ++members.count;
      }
    }
    // At most 1 and at most A_S / A_R (reciprocity): scale the member
    // weights alike.
    const double f = area_of(s) * sum / n, f_max = std::min(1.0, area_of(s) / area_of(r)),
                 scale = f > f_max ? f_max / f : 1.0;
    for (int k = 0; k < members.count; ++k) members.weight[k] *= static_cast<float>(scale);
    const float v = facing_pairs > 0 ? static_cast<float>(open) / facing_pairs : 0.0f;
    return {r, s, static_cast<float>(f * scale), v};
  }

  // F B of a link: the source element's radiosity, or a source cluster's
  // sampled members' (none where no sample saw the receiver: F = 0).
  Rgb transfer(const Link& l) const {
    Rgb t;
    if (is_cluster(l.source) && l.samples == kNoSamples) return t;
    if (!is_cluster(l.source)) {
      const Rgb& b = elements_[l.source].radiosity;
      const double f = factor(l);
      for (int c = 0; c < 3; ++c) t[c] = f * b[c];
      return t;
    }
    const MemberSamples& m = samples_[l.samples];
    for (int k = 0; k < m.count; ++k) {
      const Rgb& b = elements_[m.member[k]].radiosity;
      for (int c = 0; c < 3; ++c) t[c] += m.weight[k] * b[c];
    }
    return t;
  }

  // Lambert's formula (exact inner integral) averaged by quadrature over
  // the smaller of the two, and reciprocity A_R F_RS = A_S F_SR: a fixed
  // rule over a large receiver misses how its factor peaks next to a small
  // nearby source (measured: leaf errors of 25-50% in the furnace).
  static double unoccluded_factor(const Element& R, const Element& S) {
    return S.area < R.area
               ? S.area / R.area * receiver_mean_form_factor(S.triangle, S.normal, R.triangle)
               : receiver_mean_form_factor(R.triangle, R.normal, S.triangle);
  }

  Link make_link(std::uint32_t r, std::uint32_t s, MemberSamples& members) const {
    if (is_cluster(r) || is_cluster(s)) return make_cluster_link(r, s, members);
    const Element& R = elements_[r];
    const Element& S = elements_[s];
    const double f = unoccluded_factor(R, S);
    SampleStream rng(options_.seed, r, s + 1);
    const float v = static_cast<float>(visible_fraction(R, S, options_.visibility_rays, rng));
    return {r, s, static_cast<float>(f), v};
  }

  // Fraction of n rays between stratified points of the two that no
  // surface blocks; the source's strata in another order (5 is prime to the
  // grid sizes used), so the pairs do not join like parts of the two ends.
  double visible_fraction(const Element& R, const Element& S, int n, SampleStream& rng) const {
    n = std::max(1, n);
    int open = 0;
    for (int k = 0; k < n; ++k) {
      const auto u = stratified_2d(k, n, rng), w = stratified_2d((5 * k + 3) % n, n, rng);
      const Vec3 a = sample_triangle(R.triangle, u[0], u[1]) + R.normal * rays_.offset();
      const Vec3 b = sample_triangle(S.triangle, w[0], w[1]) + S.normal * rays_.offset();
      open += rays_.occluded(a, b) ? 0 : 1;
    }
    return static_cast<double>(open) / n;
  }

  // 0: keep; 1: split the receiver; 2: split the source; 3: open a
  // cluster's self-link.
  int choose_split(Link& l) const {
    if (is_cluster(l.receiver) || is_cluster(l.source)) return choose_cluster_split(l);
    const Element& R = elements_[l.receiver];
    const Element& S = elements_[l.source];
    const double source = brightness(S);
    const double unoccluded = R.area * l.form_factor * source;
    double transported = unoccluded * l.visibility;
    bool partial = l.visibility > 0 && l.visibility < 1;
    // A link whose few rays all hit may still be partly visible (a
    // penumbra the rays missed): it would carry nothing and never be
    // refined, and its receiver's leaves would all be dark (the Cornell
    // box's red wall behind the tall block came out 20% too dark). Where it
    // could carry ten times the threshold it is tested again with more
    // rays and refined if any gets through.
    const double epsilon = options_.epsilon / R.focus;
    if (l.visibility == 0 && l.samples != kConfirmedHidden &&
        unoccluded > kHiddenCheckPower * epsilon * emitted_) {
      SampleStream rng(options_.seed ^ kHiddenCheckStream, l.receiver, l.source + 1);
      const double v = visible_fraction(R, S, kHiddenCheckRays, rng);
      recheck_rays_ += kHiddenCheckRays;
      if (v > 0)
        partial = true, transported = unoccluded * v;
      else
        l.samples = kConfirmedHidden;  // not looked at again in later passes
    }
    const double threshold = epsilon * emitted_ * (partial ? 0.1 : 1.0);
    // BFA: the power the link carries bounds the error of the total. It
    // does not bound what a coarse link hands each leaf under its receiver
    // (the receiver's mean factor): near creases single leaves err by 25% in
    // the furnace, and a per-link test on the factor's variation made that
    // worse, as many links just under any per-link threshold add up.
    if (!(transported > threshold)) return 0;
    const double min_area = options_.min_area * total_area_ / R.focus;
    const bool can_r = R.area > min_area, can_s = S.area > min_area;
    if (!can_r && !can_s) return 0;
    if (can_r && (!can_s || R.area >= S.area)) return 1;
    return 2;
  }

  // Links with a cluster end open a cluster, never an element: elements are
  // only subdivided for element-to-element links, where the factor is
  // computed exactly. A cluster receives only where it is planar and
  // options_.cluster_receivers asks for it: a cluster facing every way
  // would hand the same light to all its members (measured: Cornell box
  // surfaces 10-16% off the full solve), and a planar one spreads its
  // samples' visibility over all members (measured: a floor point under a
  // block lit, 50% off, on an adaptive Cornell mesh); other cluster
  // receivers always open. Near pairs open, the larger end first, unless
  // the source is too dim for any factor to matter; far ones by BF
  // refinement as for elements.
  int choose_cluster_split(const Link& l) const {
    if (l.receiver == l.source) return 3;
    const bool receiver_cluster = is_cluster(l.receiver), source_cluster = is_cluster(l.source);
    if (receiver_cluster &&
        !(options_.cluster_receivers && clusters_[l.receiver & ~kClusterBit].planar))
      return 1;
    const double rr = radius_of(l.receiver), rs = radius_of(l.source);
    // The end to open: a cluster (elements are split only between elements).
    const int open = !source_cluster ? 1 : (!receiver_cluster || rs >= rr ? 2 : 1);
    const double distance = length(center_of(l.source) - center_of(l.receiver));
    double brightest, power;
    if (source_cluster) {
      const Cluster& c = clusters_[l.source & ~kClusterBit];
      brightest = c.brightest;
      power = c.power;
    } else {
      const Element& e = elements_[l.source];
      brightest = brightness(e);
      power = brightest * e.area;
    }
    // Partly hidden links to a cluster receiver spread their shadow evenly
    // over its members: refine them ten times further, as between elements.
    const bool partial = receiver_cluster && l.visibility > 0 && l.visibility < 1;
    const double focus = receiver_cluster ? 1.0 : elements_[l.receiver].focus;
    const double threshold = options_.epsilon / focus * emitted_ * (partial ? 0.1 : 1.0);
    const double area_r = area_of(l.receiver);
    // Near pairs (the sampled factor noisy, the kernel's 1/r^2 unbounded)
    // open unless the source is too dim to matter at any distance: R gets
    // at most A_R B_max, and at most all that leaves S, P_S (reciprocity,
    // A_R F_RS = sum A_k F_kR <= sum A_k); the estimate is clamped alike.
    // (Reflectors are dark in the first pass; their near links stay until
    // a later pass decides them with their radiosity.) Corridor.mgf at the
    // default epsilon: 7.0 M -> 5.4 M links, 10.3 s -> 6.9 s, the floor and
    // walls unchanged; adaptive Cornell meshes: the same error over seeds.
    if (distance < 2 * (rr + rs)) return std::min(area_r * brightest, power) > threshold ? open : 0;
    // A bound, not the sampled estimate: deciding on the estimate keeps
    // the links whose few samples came out low and refines the high ones,
    // a bias toward dark (measured: furnace 1% low). The kernel is at
    // most 1 / (pi d^2) with d the gap between the bounding spheres, so
    // F_RS B_S is at most B_max (F <= 1) and at most the source's power
    // P_S = sum A_k B_k over pi gap^2: a cluster holding one bright spot
    // (corridor.mgf's ceiling above its lamps) is bounded by its power,
    // not by its area at the spot's radiosity (corridor.mgf at the default
    // epsilon: 8.5 M links -> 7.0 M, the same floor).
    const double gap = distance - rr - rs;
    const double transported = area_r * std::min(brightest, power / (std::numbers::pi * gap * gap));
    return transported > threshold ? open : 0;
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
      for (int c = 0; c < 3; ++c) up[c] = el.emission[c] + el.rho[c] * here[c];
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

  // Each cluster's brightest member, for the BF bound of links from it.
  // Children come after their parent (built depth first): one backward pass.
  void update_brightest() {
    for (std::size_t i = clusters_.size(); i-- > 0;) {
      Cluster& c = clusters_[i];
      c.brightest = c.power = 0;
      if (c.first_child >= 0) {
        for (std::int32_t child : {c.first_child, c.second_child}) {
          const Cluster& sub = clusters_[static_cast<std::size_t>(child)];
          c.brightest = std::max(c.brightest, sub.brightest);
          c.power += sub.power;
        }
        continue;
      }
      for (std::uint32_t k = c.begin; k < c.end; ++k) {
        const Element& e = elements_[order_[k]];
        const double b = brightness(e);
        c.brightest = std::max(c.brightest, b);
        c.power += e.area * b;
      }
    }
  }

  const RayCaster& rays_;
  HierarchicalOptions options_;
  std::vector<Cluster> clusters_;
  std::vector<std::uint32_t> order_;   // top elements in cluster order
  std::vector<double> area_prefix_;    // prefix sums of their areas
  HugeVector<MemberSamples> samples_;  // of the cluster-source links
  HugeVector<Element> elements_;
  HugeVector<Link> links_;
  HugeVector<Link> spare_links_;
  std::vector<std::size_t> receiver_start_;  // links_[receiver_start_[i], ..[i + 1]) gather into i
  std::size_t top_count_ = 0;
  double total_area_ = 0, emitted_ = 0;
  std::uint64_t rays_cast_ = 0;
  mutable std::atomic<std::uint64_t> recheck_rays_{0};  // counted by choose_split's threads
};

}  // namespace

double default_top_edge(const mesh::Scene& scene) {
  return scene.bounds().diagonal() / 6;
}

mesh::MeshOptions top_mesh_options(const mesh::Scene& scene, const HierarchicalOptions& options,
                                   mesh::MeshOptions base) {
  base.max_edge = options.top_edge > 0 ? options.top_edge : default_top_edge(scene);
  if (base.contact_spacing <= 0)
    base.contact_spacing = mesh::refined_contact_spacing(scene, base.max_edge);
  return base;
}

mesh::PatchMesh solve_hierarchical(const mesh::Scene& scene, const HierarchicalOptions& options,
                                   HierarchicalStats* stats, const ProgressFn& progress) {
  return solve_hierarchical(mesh::mesh_scene(scene, top_mesh_options(scene, options)), options,
                            stats, progress);
}

mesh::PatchMesh solve_hierarchical(const mesh::PatchMesh& top_mesh,
                                   const HierarchicalOptions& options, HierarchicalStats* stats,
                                   const ProgressFn& progress) {
  const PatchSet top = PatchSet::from_mesh(top_mesh);
  const RayCaster rays(top);
  Hierarchy h(top, rays, options);
  if (progress) progress("hierarchical", 0.0);
  h.link_top_level();
  long long iterations = 0;
  double residual = 0;
  int passes = 0;
  double refine_seconds = 0, sweep_seconds = 0;
  // Refine-solve passes (each refinement decides with the radiosities of
  // the last solve) until the oracle splits no more links.
  auto refine_and_solve = [&](double progress_from, double progress_to) {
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
      if (progress)
        progress("hierarchical", progress_from + (progress_to - progress_from) * (pass + 1) /
                                                     options.refine_passes);
      if (refined == 0 && pass > 0) break;
    }
  };
  auto as_leaves = [&](const std::vector<std::uint32_t>& ids) {
    std::vector<Leaf> out;
    out.reserve(ids.size());
    for (std::uint32_t id : ids) {
      const auto& e = h.elements()[id];
      out.push_back({e.triangle, e.centroid, e.surface, e.rho, e.emission, e.radiosity});
    }
    return out;
  };
  const int solves = 1 + std::max(0, options.variation_passes);
  Stopwatch pass_clock;
  refine_and_solve(0, 1.0 / solves);

  // Variation passes: where the solved leaves' radiosity jumps between
  // neighbours (shadow edges, the light's surroundings, and the blotches
  // of links ending at coarse levels), the links that reach the worst
  // leaves are refined further; everything else keeps its links.
  std::vector<AdaptivePass> variation_passes;
  const std::size_t first_leaves = h.leaves().size();
  const auto leaf_budget =
      static_cast<std::size_t>(options.max_leaf_growth * static_cast<double>(first_leaves));
  for (int pass = 0; pass < solves && options.variation_passes > 0; ++pass) {
    const std::vector<std::uint32_t> ids = h.leaves();
    std::vector<std::uint32_t> leaf_of_patch;
    const mesh::PatchMesh solved =
        conforming_leaf_mesh(as_leaves(ids), top.origin, top.scale, {}, &leaf_of_patch);
    const std::vector<double> patch_variation = lighting_variation(solved);
    std::vector<double> variation(ids.size(), 0.0);
    for (std::size_t p = 0; p < patch_variation.size(); ++p)
      variation[leaf_of_patch[p]] = std::max(variation[leaf_of_patch[p]], patch_variation[p]);
    const std::vector<std::uint32_t> ranked = worst_first(variation, options.variation);
    // A marked leaf is expected to become about four.
    std::size_t marked = 0;
    if (pass + 1 < solves && leaf_budget > ids.size())
      marked = std::min(ranked.size(), (leaf_budget - ids.size()) / 3);
    variation_passes.push_back({.patches = h.top_count(),
                                .leaves = ids.size(),
                                .marked = marked,
                                .max_variation = variation.empty() ? 0.0 : std::ranges::max(variation),
                                .seconds = pass_clock.seconds()});
    pass_clock.restart();
    if (marked == 0) break;
    for (std::size_t k = 0; k < marked; ++k) h.emphasize(ids[ranked[k]], kEmphasis);
    refine_and_solve(static_cast<double>(pass + 1) / solves,
                     static_cast<double>(pass + 2) / solves);
  }

  double gather_seconds = 0;
  std::uint64_t gathered_links = 0;
  if (options.final_gather) {
    Stopwatch clock;
    gathered_links = h.final_gather();
    gather_seconds = clock.seconds();
  }

  const std::vector<std::uint32_t> leaves = h.leaves();
  std::vector<Leaf> leaf_records = as_leaves(leaves);
  {
    std::vector<Rgb> leaf_radiosity;
    for (const Leaf& leaf : leaf_records) leaf_radiosity.push_back(leaf.radiosity);
    check_finite(leaf_radiosity, "hierarchical");
  }
  mesh::PatchMesh out =
      conforming_leaf_mesh(leaf_records, top.origin, top.scale, top_mesh.surface_names);
  average_vertex_radiosity(out);
  if (stats) {
    stats->top_elements = h.top_count();
    stats->clusters = h.cluster_count();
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
    stats->gather_seconds = gather_seconds;
    stats->gathered_links = gathered_links;
    stats->variation_passes = std::move(variation_passes);
  }
  return out;
}

}  // namespace rad
