// The hierarchical solver's internals, shared by radiosity/hierarchical.cpp
// (the solve, its variation passes), leaf_output.cpp (the output mesh) and
// the files here that implement the Hierarchy: refine.cpp (the oracle and
// the links' refinement), transport.cpp (clusters, link factors and
// visibility), gather.cpp (sweeps, push-pull), final_gather.cpp (the
// final gather) and occluders.cpp (its correction behind occluders close
// to a leaf). Not included anywhere else.
#pragma once

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <optional>
#include <span>
#include <utility>
#include <vector>

#include "mesh/geometry.h"
#include "parallel/huge_pages.h"
#include "radiosity/hierarchical.h"
#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"
#include "radiosity/sampling.h"

namespace rad::hierarchy_detail {

// What a receiver gathers over links: sum F B and sum F, and for the
// normalisation of enclosed leaves (normalised_light) sum v B and sum v,
// with v the variance of each link's factor estimate.
struct Incoming {
  Rgb light, noisy_light;
  double factor = 0, noise = 0;
  double noise_ratio = 0;  // the largest variance / F of one contribution
  // One contribution: F B, F and the variance of F.
  void add(Rgb fb, double f, double variance) {
    light = light + fb;
    factor += f;
    noise += variance;
    if (f > 0 && variance > 0) {
      noisy_light = noisy_light + fb * (variance / f);
      noise_ratio = std::max(noise_ratio, variance / f);
    }
  }
  Incoming& operator+=(const Incoming& o) {
    light = light + o.light;
    noisy_light = noisy_light + o.noisy_light;
    factor += o.factor;
    noise += o.noise;
    noise_ratio = std::max(noise_ratio, o.noise_ratio);
    return *this;
  }
};

// An enclosed leaf's light with its factors summing to 1 (coverage.h).
// They sum to F = 1 + D instead; the best guess of the error sum_l dF_l B_l
// given sum_l dF_l = D spreads D over the links by the variance of their
// estimates (the conditional mean of independent errors), so it is taken
// out at the variance-weighted mean radiosity of the sources, not at all
// of them in proportion: a lamp's exact link keeps its light while a noisy
// cluster estimate of the walls takes the correction (proportional
// scaling made cube.mgf's surfaces 1.5-2x worse). Where no estimate is
// noisy, proportional; and never at a mean above the proportional one
// (normalised_light). (Taking a D far beyond the noise out in proportion
// instead, alpha = sum v / (sum v + D^2), made cube.mgf with a one-sided
// lamp 0.40% -> 1.02% RMS.) Where F > 1 the correction is blended with the
// proportional one as far as needed to keep every link's coefficient
// F_l - D w_l non-negative (w_l its variance's share): a negative one made
// the corrected sweep's operator expand, and corridor.mgf diverged (its
// residual 0.41 after 526 sweeps). With non-negative coefficients that sum
// to 1 each leaf gathers a weighted mean. Not applied where F is off by more than half and
// by more than three standard deviations of its estimate (a leaf partly
// hidden under its enclosed top element: normalising would light what is
// dark); the first solve's cluster links alone err that much (the
// furnace's leaves came out with F from 0.36 to 1.79).
Rgb normalised_light(const Incoming& in);
constexpr double kMaxNormalisation = 0.5;
inline bool normalisable(const Incoming& in) {
  return in.factor > 0 && std::fabs(in.factor - 1) <= kMaxNormalisation + 3 * std::sqrt(in.noise);
}

// The total factor a leaf gathers with where it is not normalised: its
// links' sum F, but at most max(1, kMaxGain / rho). No receiver sees more
// than its hemisphere; a sum over 1 is the error of coarse estimates (an
// ancestor's mean view pushed down to a leaf at the foot of a wall: 1.14
// on the Cornell box, balanced by its neighbours under 1, so left as it
// is), but where rho F reaches 1 a leaf gathers more than it reflects
// and the sweeps diverge (soda.mgf: 477 leaves with rho F > 1, one with
// F = 2.8 on a cylinder; the residual grew 0.6% per sweep). With the cap
// every leaf's gain is at most max(rho, kMaxGain) < 1.
constexpr double kMaxGain = 0.95;
inline double gathered_factor(double rho, double factor) {
  return rho > 0 ? std::min(factor, std::max(1.0, kMaxGain / rho)) : factor;
}

struct Element {
  std::array<Vec3, 3> triangle;  // local coordinates of the ray caster's frame
  Vec3 normal, centroid;
  double area = 0;
  std::uint32_t surface = 0;
  std::int32_t parent = -1, first_child = -1;  // four children, contiguous
  Rgb rho, emission;
  Rgb radiosity;      // at this level (area mean of its leaves after pull)
  Incoming gathered;  // over its own links this sweep (before reflection)
  // Variation-driven refinement (HierarchicalOptions::variation_passes):
  // the oracle's thresholds are divided by this, the largest emphasis of
  // any leaf under the element (children inherit their parent's).
  float focus = 1;
  // Under a top element that is enclosed (coverage.h): what its leaves
  // gather is normalised to a total factor of 1 (normalised_light), and
  // the oracle weighs a source against the radiosity the receiver already
  // sees (Hierarchy::source_weight).
  std::uint8_t enclosed = 0;
  // Which of its edges lie on the top element's discontinuities (bit k:
  // triangle[k] to triangle[k + 1]; PatchMesh::discontinuities).
  std::uint8_t discontinuities = 0;
  // From the last sweep: the factors of its own and its ancestors' links
  // (and clusters'), their noise, and the mean radiosity they bring,
  // gathered / factor. Before the first, the scene's mean emission: what a
  // receiver sees in a uniformly emitting enclosure (the furnace), and
  // next to nothing in a room lit by small lamps, where the first pass is
  // then plain BF.
  double total_factor = 0, factor_noise = 0;
  Rgb incoming;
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
  double darkest = 0;    // smallest channel of any member's (the larger of the two)
  double power = 0;      // sum of the members' areas times that channel
  std::int32_t parent = -1;
  Box3 bounds;          // of its members' corners (their shafts, shaft.h)
  bool planar = false;  // members in one plane, facing the same way
  Vec3 normal;          // of that plane, where planar
  double offset = 0;    // dot(normal, x) on that plane
  Incoming gathered;    // as a receiver: over its links this sweep
};

// Link ends: an element index, or a cluster index with this bit set.
constexpr std::uint32_t kClusterBit = 0x80000000u;
inline bool is_cluster(std::uint32_t node) {
  return (node & kClusterBit) != 0;
}

// A receiver and a source to link. Trivially copyable (std::pair is
// not), so that a round's pairs join into an array whose pages the
// parallel copy touches first (kAssignedBeforeRead below).
struct LinkPair {
  std::uint32_t first, second;
};
using PairList = HugeVector<LinkPair>;
// Links per chunk of a refinement round's pair building, at most.
constexpr std::size_t kPairChunk = 4096;

constexpr std::uint32_t kNoSamples = 0xffffffffu;
// An element link (no member samples) whose rays and second look all hit.
constexpr std::uint32_t kConfirmedHidden = 0xfffffffeu;
constexpr int kMaxClusterSamples = 8;
// Member samples are compacted between refinement rounds past this many.
constexpr std::size_t kCompactSamplesFrom = std::size_t{1} << 20;
// The final gather's rays per partly visible element link and leaf, and
// its random stream (apart from the links' own). With 16 the penumbrae
// were mottled leaf by leaf (a visible fraction's noise sqrt(v(1-v)/n)
// is 12% there); 64 cost the Cornell box 8% more time.
constexpr int kFinalGatherRays = 64;
constexpr std::uint64_t kFinalGatherStream = 0x5bd1e995ULL;
constexpr std::uint64_t kPointGatherStream = 0x85ebca6bULL;
// The second look at links whose rays all hit: its rays, its random
// stream, and the unoccluded power, in refinement thresholds, that earns
// it. Looking at every link that could be refined as partial (0.1 of the
// threshold) cost corridor.mgf 35% more time and made cube.mgf brighter
// than its reference at points on its objects (0.83% -> 1.04% RMS; not
// understood); at 10 both are as before and the Cornell box keeps the fix.
constexpr int kHiddenCheckRays = 16;
constexpr double kHiddenCheckPower = 10;
// A hidden verdict from n rays that all hit still allows a visible
// fraction up to 3 / n (the rule of three, 95%): the second look casts
// enough rays that a link `power` thresholds strong unoccluded, judged
// hidden, carries under one threshold at that bound (16 to 196; square
// counts prime to 5, the strata's pairing). With 16 for all, cube.mgf's
// wall top element under the ceiling square over its lamp (120,000, seen
// only through the 1 cm gap above the lamp: 2% of it) was judged hidden,
// and the link's 4 carried rays then found 29% of it open: 805 against
// the reference's 751 over a 1 m^2 of wall (docs/accuracy.md).
inline int hidden_check_rays(double power) {
  static constexpr std::array<int, 5> kCounts = {kHiddenCheckRays, 36, 64, 144, 196};
  for (const int n : kCounts)
    if (n >= 3 * power) return n;
  return kCounts.back();
}
constexpr std::uint64_t kHiddenCheckStream = 0x27d4eb2fULL;
// The smooth-link test's rays (smooth_link_split), and the deepest
// subdivision it asks of a receiver (BF's levels for a link of at most
// 65 thresholds: 3 on balanced ends).
constexpr std::uint64_t kSmoothCheckStream = 0x9e3779b1ULL;
constexpr int kMaxSmoothLevels = 3;
constexpr std::uint64_t kCarriedStream = 0x165667b1ULL;
// Links that, unoccluded, add less than this share of a leaf's radiosity
// keep their own visibility (the noise of their few rays is a fraction of it).
constexpr double kFinalGatherShare = 0.01;
constexpr double kNearLink = 1.5;
constexpr double kSourceSpread = 0.02;
constexpr int kSourceLevels = 3;  // source_radiosity's depth below the source
// An unoccluded factor takes the 3-point rule (receiver_mean_form_factor_far)
// where the larger end is this many of the smaller one's radii away.
constexpr double kFarRule = 8;
// Per link during the final gather (Hierarchy::near_): in its receiver's
// interpolants, near (its factor per leaf), direct (direct_open), hidden
// (direct_hidden), or near and one of those (bits).
constexpr std::uint8_t kGatherNear = 1, kGatherDirect = 2, kGatherHidden = 4;
// An element's link to a source cluster close by (Hierarchy::near_pair):
// gathered per leaf and point by near_cluster_light, with these many
// cosine rays (a multiple of 4: stratified) and points by power, each
// kind one packet of eight rays.
constexpr std::uint8_t kGatherNearCluster = 8;
constexpr int kNearClusterRays = 8, kNearClusterPoints = 4;
// The thresholds an element's link to a near source cluster may carry
// before it is opened (choose_cluster_split). At 1, office3.mgf kept 3.07 M
// such links of its 5.42 M (64 per leaf) at the default epsilon; at 4,
// 43 per leaf in 40% less time and memory, every scene's smooth local RMS
// within 0.04 points or lower (docs/performance.md); at 16, office2.mgf's
// 1.41 -> 1.97%.
constexpr double kNearClusterSlack = 4;
// How far a leaf's total factor may exceed 1 before the links its near
// clusters overlap give up the excess (Hierarchy::without_overlap).
constexpr double kOverlapTolerance = 0.2;
constexpr std::uint64_t kNearClusterStream = 0xd6e8feb8ULL, kNearClusterPointStream = 0x1b873593ULL;
// A leaf's link to a source close by (near_link's reach), out of its
// plane, whose unoccluded factor is at least this is an occluder: the
// leaf's ancestors' far links to sources behind it are seen with the
// leaf's (or a point's) own rays (Hierarchy::behind_occluders), not
// through the ancestors' interpolants, whose visibility rays from all over
// the ancestor decided (the Cornell box's floor at the blocks' feet came
// out 5.7% bright; 3.6% with them).
constexpr double kOccluderFactor = 0.02;
constexpr std::uint64_t kOccludedStream = 0x9e3779b1ULL, kOccludedPointStream = 0x7f4a7c15ULL;
// Rays per leaf (and gather point) for the visibility of its direct light.
// In a penumbra the visible fraction's noise, sqrt(v (1 - v) / n), was a
// tenth of the direct light at 32: the Cornell box's floor smooth RMS
// 1.55% -> 1.33% over three seeds at 64 (32 more only where the first 32
// came out partly open did as well, 1.40% against 1.40% in the end, but
// that stopping rule is biased by up to 0.6% of the direct light where
// nearly all of it is seen: (1 - v) P(all open) / 2).
constexpr int kDirectRays = 64;
// Rays per leaf (and point) for the pool of faint partly visible links of
// other sources (Hierarchy::add_faint): with 16 office2.mgf's ceiling
// beside the lamp housings was mottled; 32 cost the Cornell box 4% more
// time than 16, 64 another 6%.
constexpr int kFaintRays = 32;
constexpr std::uint64_t kDirectStream = 0xc2b2ae35ULL;
// Variation passes divide a marked leaf's thresholds by 4 (about a level
// of subdivision under BF refinement), down to a 1024th at most.
constexpr float kEmphasis = 4, kMaxFocus = 1024;

// Unblocked rays of a link's visibility rays, as counts (exact fractions).
struct Visibility {
  std::uint8_t open = 0, rays = 0;
  double fraction() const { return rays > 0 ? static_cast<double>(open) / rays : 0.0; }
  bool partial() const { return open > 0 && open < rays; }
  bool drawn() const { return rays > 0; }
};

// The visibility a link transports: its rays' open fraction weighted by
// the form factor's kernel at their ends, sum_k K_k V_k / sum_k K_k with
// K = cos_R cos_S / r^2, in 255ths. F = F_unoccluded times this is the
// ray-traced estimate of the occluded factor, int K V / int K (Wallace,
// Elmquist & Haines 1989; Cohen & Wallace 1993, sec. 4.9), with its
// unoccluded part exact. The plain fraction of the rays is the visibility
// of uniformly drawn point pairs: where the occluded pairs are those with
// the larger kernel (a block face and the far floor the other block hides,
// the tall block's front and the floor before it) it took 0.3-0.7% off the
// total factor of every block face on the Cornell box (against rays from
// its leaves), and the blocks came out 0.3% dark.
struct WeightedVisibility {
  std::uint8_t level = 0, rays = 0;
  double fraction() const { return level / 255.0; }
  bool drawn() const { return rays > 0; }
};

// Visibility rays of consecutive links in shared packets of eight
// (RayCaster::open_segments), each drawn as Hierarchy::visible_rays draws
// it: a link's four default rays had filled half a packet, which costs
// Embree about as much as a full one. Each ray counts for its own link
// alone, so the results are those of a packet per link.
class PackedVisibility {
 public:
  explicit PackedVisibility(const RayCaster& rays) : rays_(rays) {}
  ~PackedVisibility() { flush(); }
  PackedVisibility(const PackedVisibility&) = delete;
  PackedVisibility& operator=(const PackedVisibility&) = delete;
  // n rays from R (or from `from_point` on it) to S into *out, which must
  // stay put until flush(); n is clamped to [1, 255].
  void add(const std::array<Vec3, 3>& R, Vec3 r_normal, const std::array<Vec3, 3>& S, Vec3 s_normal,
           int n, SampleStream& rng, Visibility* out, const Vec3* from_point = nullptr);
  // The same rays (the same draws from rng), weighted by the kernel.
  void add_weighted(const std::array<Vec3, 3>& R, Vec3 r_normal, const std::array<Vec3, 3>& S,
                    Vec3 s_normal, int n, SampleStream& rng, WeightedVisibility* out);
  void flush();

 private:
  // A weighted link whose rays are not all back yet.
  struct Pending {
    WeightedVisibility* out;
    double weight = 0, open_weight = 0;
    int open = 0, left = 0;
  };
  template <class Record>
  void draw(const std::array<Vec3, 3>& R, Vec3 r_normal, const std::array<Vec3, 3>& S,
            Vec3 s_normal, int n, SampleStream& rng, const Vec3* from_point, Record record);
  void finish_pending();

  const RayCaster& rays_;
  Vec3 from_[8], to_[8];
  Visibility* owner_[8] = {};  // counted rays' links
  int pending_of_[8] = {};     // weighted rays' links (-1: counted)
  double weight_[8] = {};
  // At most eight links finish in a packet, and one more is under way.
  std::array<Pending, 9> pending_;
  int pending_count_ = 0;
  int count_ = 0;
};

struct Link {
  std::uint32_t receiver, source;
  // Between elements the unoccluded factor, so that a link whose few rays
  // all hit still shows what it could carry; with a cluster end the
  // sampled estimate, visibility included. factor() is what it carries.
  float form_factor;
  // `seen`: the rays every decision reads (the oracle, the second look,
  // the final gather's choice of links to gather again). `carried`:
  // independent rays, drawn once the links are final, for the element
  // links whose fate a decision on `seen` could have changed; factor()
  // transports them, weighted by the kernel (WeightedVisibility). A link
  // is kept when its rays came out all open or
  // all blocked and refined when they came out partial, so the kept links'
  // own rays are a biased sample of their visibility (Monte Carlo
  // selection): the Cornell box came out 0.2-0.8% dark on every surface.
  Visibility seen;
  WeightedVisibility carried;
  // From a source cluster: its sampled members (MemberSamples) or
  // kNoSamples; between elements kNoSamples or kConfirmedHidden.
  std::uint32_t samples = kNoSamples;
};

// A link's factors at its receiver's three inner points (Corners).
struct InnerFactors {
  std::array<double, 3> at;
};

// The Monte Carlo terms of a cluster-source link: F_RS B_S is estimated as
// sum_k weight_k B(member_k), each member's own radiosity, so a bright
// member is not averaged with dark ones and a member facing away weighs 0.
// One per ray that came out open: a link's count is its seen.open.
struct MemberSample {
  std::uint32_t member;
  float weight;
};
// A link's samples as draw_cluster_link and finish_cluster_link make them.
struct MemberSamples {
  std::array<MemberSample, kMaxClusterSamples> at{};
  int count = 0;
};
// A cluster link between its draw and its finish (make_links): its facing
// pairs' terms and source members, its rays' first index in the batch.
struct PendingClusterLink {
  std::uint32_t r = 0, s = 0;
  int n = 0, facing = 0, first = 0;
  std::array<double, kMaxClusterSamples> terms{};
  std::array<std::uint32_t, kMaxClusterSamples> sampled{};
  MemberSamples* members = nullptr;  // where the source is a cluster
  Link* out = nullptr;
};

}  // namespace rad::hierarchy_detail
namespace rad {
// Arrays of these made with a size are filled in parallel loops, every
// element assigned before it is read: link arrays (a round's new links,
// its kept links, the grouping's output); the inner-point factors (zeroed
// by one thread, the Cornell box's 0.6 M took 50 ms of page faults); a
// round's drawn samples (make_links), one slot per source-cluster pair.
template <>
inline constexpr bool kAssignedBeforeRead<hierarchy_detail::Link> = true;
template <>
inline constexpr bool kAssignedBeforeRead<hierarchy_detail::InnerFactors> = true;
template <>
inline constexpr bool kAssignedBeforeRead<hierarchy_detail::MemberSamples> = true;
// Elements are made by copying their parent (make_children).
template <>
inline constexpr bool kAssignedBeforeRead<hierarchy_detail::Element> = true;
// A round's pairs, joined from its chunks in parallel.
template <>
inline constexpr bool kAssignedBeforeRead<hierarchy_detail::LinkPair> = true;
}  // namespace rad
namespace rad::hierarchy_detail {

// What an element sends, for the oracle's bounds: the largest channel of
// its radiosity or emission (before the first sweep only emitters shine).
inline double brightness(const Element& e) {
  return std::max(e.radiosity.max(), e.emission.max());
}

// A link from a source cluster that holds member samples.
inline bool has_samples(const Link& l) {
  return is_cluster(l.source) && l.samples != kNoSamples;
}
inline bool is_cluster_link(const Link& l) {
  return is_cluster(l.receiver) || is_cluster(l.source);
}
// What an element link transports of its unoccluded factor: its carried
// visibility once drawn, else its seen one; and from how many rays.
inline double visible_fraction(const Link& l) {
  return l.carried.drawn() ? l.carried.fraction() : l.seen.fraction();
}
inline int visibility_sample_count(const Link& l) {
  return l.carried.drawn() ? l.carried.rays : l.seen.rays;
}
inline double factor(const Link& l) {
  if (is_cluster_link(l)) return l.form_factor;
  return static_cast<double>(l.form_factor) * visible_fraction(l);
}

// A point where the final gather evaluates the radiosity: on a leaf, in
// the ray caster's frame (just inside the leaf, off its edges).
struct GatherPoint {
  std::uint32_t leaf = 0;
  Vec3 position;
};

// An emitter's link in a leaf's gather: the source, its weight for
// sampling (its unoccluded factor at the leaf, or point, times what the
// leaf reflects of it), and that factor.
struct DirectTerm {
  std::uint32_t source = 0;
  double weight = 0;
  double factor = 0;
};
// Emitters' links whose visibility a leaf's gather takes with its own
// rays, and what they bring unoccluded.
struct DirectPool {
  std::vector<DirectTerm> terms;
  Incoming unoccluded;
  int rays = kDirectRays;  // per leaf (or point)
};

// What a leaf's first final gather drew that its next passes reuse
// (HierarchicalOptions::final_gathers): its rays' outcomes, which depend on
// where the sources are and not on their light. The second pass had cast
// as many rays as the first, 8% of the Cornell box's solve. Entries are
// read back in the order written, each under the key of what it holds (a
// link, a pool of direct terms); the first that does not match (the
// leaf's new radiosity sent a faint partly visible emitter into its
// doubtful pool) ends the replay, and the rest of the leaf's gather casts
// its rays anew, from the same streams. The kinds of entry are in a key's
// top byte.
constexpr std::uint64_t kTapeKindMask = 0xffULL << 56;
constexpr std::uint64_t kTapePartial = 1ULL << 56, kTapeBehind = 2ULL << 56, kTapePool = 3ULL << 56,
                        kTapeTerms = 4ULL << 56, kTapeTerm = 5ULL << 56;
struct TapeEntry {
  std::uint64_t key = 0;
  double a = 0, b = 0;
};
class GatherTape {
 public:
  enum class Mode : std::uint8_t { kRecord, kReplay };
  GatherTape(std::vector<TapeEntry>& entries, Mode mode) : entries_(entries), mode_(mode) {}
  // Replaying: the next entry if it has this key; else null, and the
  // replay ends.
  const TapeEntry* replay(std::uint64_t key) {
    if (!replaying_) return nullptr;
    if (next_ < entries_.size() && entries_[next_].key == key) return &entries_[next_++];
    replaying_ = false;
    return nullptr;
  }
  // The same for the next entry of this kind (kTapeKindMask), any key.
  const TapeEntry* replay_kind(std::uint64_t kind) {
    if (replaying_ && next_ < entries_.size() && (entries_[next_].key & kTapeKindMask) == kind)
      return &entries_[next_++];
    replaying_ = false;
    return nullptr;
  }
  void record(std::uint64_t key, double a, double b = 0) {
    if (mode_ == Mode::kRecord) entries_.push_back({key, a, b});
  }

 private:
  std::vector<TapeEntry>& entries_;
  Mode mode_;
  bool replaying_ = mode_ == Mode::kReplay;
  std::size_t next_ = 0;
};

// Per inner element, the final gather's linear interpolants (values at its
// three inner points) of its links taken that way, and of its direct
// links unoccluded (Hierarchy::direct_open).
struct Corners {
  // Per inner element only, at row[e] (a leaf has no interpolant of its
  // own: office3.mgf has 4,950 inner elements among 120,382, and the two
  // arrays for all of them took 52 MB). Each row is assigned by the
  // interpolants' parallel loop before it is read: zeroed on one thread
  // first, their pages were the Cornell box's final gather's 6 ms of
  // serial time (issue 17).
  std::vector<std::uint32_t> row;
  OverwrittenVector<std::array<Incoming, 3>> all, direct;
  // Each inner element's links' factors at its inner points (element e's
  // k-th link that takes them, takes_inner_factors: factors[start[e] + k]),
  // kept for a later pass over new radiosities (only those change between
  // the final gather's passes).
  std::vector<std::size_t> start;
  HugeVector<InnerFactors> factors;  // each written by the first pass, in parallel
};

class Hierarchy {
 public:
  Hierarchy(const PatchSet& top, const RayCaster& rays, const HierarchicalOptions& o);

  std::size_t top_count() const { return top_count_; }
  const HugeVector<Element>& elements() const { return elements_; }
  std::size_t link_count() const { return links_.size(); }
  // Of them, the links whose receiver is a (planar) cluster.
  std::size_t cluster_receiver_links() const {
    return receiver_start_.empty() ? 0 : receiver_start_.back() - receiver_start_[elements_.size()];
  }
  // The oracle's epsilon from the next refinement on (coarse to fine).
  void set_epsilon(double epsilon) { options_.epsilon = epsilon; }
  std::uint64_t rays() const { return rays_cast_ + recheck_rays_.load(); }

  std::size_t cluster_count() const { return clusters_.size(); }
  HierarchyMemory memory() const;

  // Initial links. With clusters, one self-link of the root cluster, which
  // the first refinement opens level by level where the oracle asks;
  // without, every pair of top elements that face each other (quadratic in
  // the number of input polygons).
  void link_top_level();

  // One refinement pass over all links with the current radiosities, in
  // rounds: decide every link's split in parallel, subdivide serially (in
  // link order, so element numbering is deterministic), create the child
  // links in parallel. The first round's kept links stay where they are
  // (no copy of the whole set per round); each later round's go to an
  // array of their own, exactly sized, until the grouping joins them all.
  // Returns the number of links refined.
  std::size_t refine();
  using LinkRounds = std::vector<HugeVector<Link>>;
  // Per link, what the oracle decided (choose_split: 0 kept, 1 or 2 the
  // end split, 3 a cluster's self-link opened; negative, a kept smooth
  // link's receiver levels); drop_links_carrying_nothing's marks alike
  // (1: dropped), for keep_unsplit. Every entry is assigned before it is
  // read, so the array is not zeroed first: on one thread, each pass's
  // first round's fresh pages were 4 ms of the Cornell box's serial
  // refinement (issue 17).
  using SplitMarks = OverwrittenVector<std::int8_t>;
  // Leaves in `links` those that `split` does not mark, in order (in
  // place: a copy sat beside the round it came from, the Cornell box's
  // links-stage peak, 1.1 M kept of 1.24 M in its fourth pass).
  static void keep_unsplit(HugeVector<Link>& links, const SplitMarks& split);

  // Cluttered scenes (many small polygons filling a volume, such as
  // classroom.mgf's 208,826 triangles) open far more source clusters per
  // receiver than surfaces do; stop with a clear error before memory runs
  // out rather than be killed.
  void check_link_budget(std::size_t deciding, std::size_t new_pairs, const LinkRounds& kept) const;

  // Member samples only the links in links_, `kept` and `more` use,
  // renumbered in their order, where those are under half of them.
  void compact_samples(LinkRounds& kept, HugeVector<Link>& more);
  // New links' member samples (drawn[slot[k]] for link k, where slot[k]
  // is not kNoSamples) packed at the end of samples_, in link order.
  void append_samples(HugeVector<Link>& links, const OverwrittenVector<std::uint32_t>& slot,
                      const HugeVector<MemberSamples>& drawn);

  // Independent visibility (Link::carried) for the element links whose
  // fate a decision on their own rays could have changed: once the links
  // are final for a solve, before its sweeps. Links drawn before keep it.
  void draw_carried_visibility();

  // Links grouped by receiver for the parallel gather (a stable counting
  // sort: within a receiver, the order they were made in, a function of the
  // input alone), and each receiver's first link in receiver_start_: the
  // links of links_ and then of each of `kept`, which is emptied.
  void group_by_receiver(LinkRounds& kept, SplitMarks& refined);
  // Once the links are final (the final gather's start), those that carry
  // nothing and that no part of the final gather reads (gather_kinds,
  // partly visible, an occluder) go: each held 20 bytes to add a zero to
  // every gather. Returns how many went.
  std::size_t drop_links_carrying_nothing();
  // What the links carry, once they are final (LinkCensus).
  LinkCensus link_census() const;
  // Each receiver's sums of its links' factors and variances (what the
  // sweeps normalise with), after any change of what the links carry.
  void sum_receiver_factors();

  // Gather over links, then push-pull; Jacobi over elements. Returns the
  // relative change of reflected power.
  double sweep();

  // What the clusters gathered, reaching each top element through its
  // ancestors (parents come first: built depth first). Empty without
  // cluster receivers, where no cluster gathers.
  std::vector<Incoming> cluster_light_of_top_elements() const;

  // Largest channel of what R reflects of S's radiosity per unit factor.
  static double reflected_max(const Element& R, const Element& S);

  static bool partly_visible(const Link& l);
  // An element link from an inner element to a source within kNearLink
  // times their radii: the final gather evaluates it per leaf.
  bool near_link(const Link& l) const;
  // An element's link from a source cluster close by (near_pair): the
  // final gather takes all such links of a leaf and its ancestors
  // together, per leaf and point (near_cluster_light).
  bool near_cluster(const Link& l) const;
  // A cluster whose bounding sphere lies wholly behind E's plane: it sends
  // E, and every leaf under E (in E's plane, with its normal), nothing.
  static bool wholly_behind(const Element& E, const Cluster& c) {
    return !(dot(E.normal, c.center - E.centroid) > -c.radius);
  }
  // An element link from an emitter whose rays came out all open (or some,
  // on the second look): the final gather takes the visibility of all such
  // links of a leaf and its ancestors together, with the leaf's own rays
  // (gather_direct). A coarse ancestor's 4 rays per link miss the part of
  // a lamp a block hides from the floor next to it (the floor within 2 mm
  // of the short block's face came out 12% bright), and one by one the
  // lamp's many small links are too faint to gather again.
  bool direct_open(const Link& l) const;
  // An emitter's element link whose rays all hit (gathered with the
  // leaf's rays all the same, apart from the open ones).
  bool direct_hidden(const Link& l) const;
  // How the final gather takes a link: kGatherDirect, kGatherHidden,
  // kGatherNear and kGatherNearCluster as the four tests above say (near_).
  std::uint8_t gather_kinds(const Link& l) const;
  // A pool's light from its visible fraction v (the open pool's: its
  // unoccluded light times v), or from its rays' sampled light and factor
  // (a doubtful pool's; v where nothing is unoccluded).
  static Incoming scaled_direct(const DirectPool& pool, double v);
  static Incoming sampled_direct(const DirectPool& pool, const Rgb& light, double f, double v);
  // gather_direct from the first pass's rays on `tape` (none: it was not
  // recorded there, or its terms are not the same).
  std::optional<Incoming> replayed_direct(const DirectPool& pool, bool scale_unoccluded,
                                          GatherTape& tape, std::uint64_t pool_key) const;
  // Source S into a leaf's pool, weighted by its factor u (that at the
  // leaf or point, or the link's mean) times what the leaf reflects of it;
  // with `unoccluded`, u and its light added to the pool's unoccluded sums.
  static void add_pool_term(DirectPool& pool, std::uint32_t source, const Element& leaf,
                            const Element& S, double u, bool unoccluded);
  // A faint partly visible link (under kFinalGatherShare) of a leaf or its
  // ancestor into the leaf's third pool.
  static void add_faint(DirectPool& pool, const Link& l, const Element& leaf, const Element& S);
  // A pool's key on a tape (kTapePool, its stream and terms).
  static std::uint64_t pool_key(const DirectPool& pool, std::uint64_t stream);
  // A pool's light with its visibility from the leaf's (or point's) rays;
  // with a tape, recorded on it or replayed from it under `pool_key`.
  Incoming gather_direct(const Element& leaf, const GatherPoint* point, const DirectPool& pool,
                         bool scale_unoccluded, SampleStream& rng, std::uint64_t& rays,
                         GatherTape* tape = nullptr, std::uint64_t pool_key = 0) const;
  // A link from a leaf to a source close by (near_link's reach) out of its
  // plane that fills kOccluderFactor of its view: an occluder, behind
  // which its ancestors' links may be hidden from it though their rays,
  // over all of the ancestor, saw them.
  bool occludes(const Link& l) const;
  // A leaf's ancestors' far element links (those in their interpolants)
  // whose sources lie behind the plane of one of its occluders (only those
  // can it hide from the leaf; none behind a room's wall at a crease).
  std::vector<std::uint32_t> links_behind_occluders(std::uint32_t leaf) const;
  // behind_links_ and behind_start_: links_behind_occluders of every leaf.
  void list_links_behind_occluders();
  // The correction to a leaf's (or point's) gather for those links: each
  // one's visibility from one ray of the leaf's (from the point) in place
  // of its link's, u (seen - p) B with u its factor at `at` (what the
  // interpolants gave it is about u p B).
  Incoming behind_occluders(std::uint32_t leaf, Vec3 at, const GatherPoint* point,
                            std::uint32_t point_index, std::uint64_t& rays,
                            GatherTape* tape = nullptr) const;

  // Ends closer than twice the sum of their radii: the kernel 1 / r^2 is
  // unbounded there, and refinement decides them by a bound
  // (choose_cluster_split), keeping the dim ones whatever their estimate.
  bool near_pair(std::uint32_t r, std::uint32_t s) const;
  static bool near_pair(double distance, double radius_r, double radius_s) {
    return distance < 2 * (radius_r + radius_s);
  }
  // The leaf under element e that holds the point with barycentrics
  // (b1, b2) of e's corners 1 and 2.
  std::uint32_t leaf_at(std::uint32_t e, double b1, double b2) const;
  // What a leaf (or a point on it) gathers from the near source clusters
  // of its own and its ancestors' links (disjoint: each part of the scene
  // is one link's source along a leaf's chain), by multiple importance
  // sampling (Veach 1997, 9.2, the balance heuristic): cosine rays from
  // the leaf, whose first hits on a front face of those clusters' members
  // find the part right in front of it, and points drawn on the clusters
  // by their power (a bright small member, which the rays seldom hit).
  // Each sample brings the radiosity of the leaf it lands on. The links'
  // own estimates drew 4 points by area over their cluster from all over
  // their receiver: the top of a lamp housing 2 cm under the classroom's
  // ceiling gathered 0.01-0.03 of the ceiling that fills its hemisphere.
  struct NearSource {
    std::uint32_t node = 0, begin = 0, end = 0;  // the cluster, its range of order_
    double power = 0, area = 0;
    double power_below = 0;  // of those before it in cluster order
  };
  Incoming near_cluster_light(const Element& leaf, const GatherPoint* point,
                              std::vector<NearSource>& sources, SampleStream& rng,
                              std::uint64_t& rays) const;

  // The final gather's sample points q_i = centroid + (corner_i - centroid)
  // / 2 (off the corners, which creases share with sources), and the
  // weights of the linear function through them at x, mu_i = 2 lambda_i -
  // 1/3 from x's barycentrics lambda (1 at q_i, 0 at the other two).
  static std::array<Vec3, 3> inner_points(const std::array<Vec3, 3>& t);
  static std::array<double, 3> inner_weights(const std::array<Vec3, 3>& t, Vec3 normal, Vec3 x);

  // Each parent's radiosity the mean of its children's (equal areas).
  void average_parents();
  Rgb average_subtree(std::uint32_t e);  // average_parents under e; e's radiosity
  // Top elements per chunk of the loops over their trees.
  std::size_t top_grain() const;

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
  // are gathered per leaf with the leaf's own rays.
  // Its steps, for a caller that also gathers points, in rounds (the
  // output's vertices and refinement, radiosity/hierarchy/leaf_output.h):
  // what every gather reads (the corner interpolants; returns the number
  // of links evaluated at inner points), the leaves' radiosity and points'
  // from the same sources (a point's random stream is first_index + its
  // index: vertex radiosity for smooth shading that is not a mean of the
  // patches around a vertex), and the leaves' radiosity set at the end.
  std::uint64_t begin_final_gather();
  // `again`: another pass follows, which replays this one's rays (GatherTape).
  OverwrittenVector<Rgb> gather_leaves(const std::vector<std::uint32_t>& leaves,
                                       bool again = false);
  // Between two passes (HierarchicalOptions::final_gathers): the leaves'
  // radiosity set, their parents' averaged, and the interpolants summed
  // again over the new radiosity (their factors kept).
  void next_final_gather(const std::vector<std::uint32_t>& leaves, std::span<const Rgb> radiosity);
  // After the last pass: the interpolants' factors given back (the points
  // read only the interpolants; the Cornell box's 0.6 M took 16 MB of the
  // output's peak).
  void end_leaf_passes();
  OverwrittenVector<Rgb> gather_points(std::span<const GatherPoint> points,
                                       std::uint32_t first_index = 0);
  void end_final_gather(const std::vector<std::uint32_t>& leaves, std::span<const Rgb> radiosity);
  void set_leaf_radiosity(const std::vector<std::uint32_t>& leaves, std::span<const Rgb> radiosity);
  // Its steps: each inner element's links at its three inner points (the
  // number of links so evaluated; none where `corners` keeps the factors
  // of an earlier call), and one leaf's gather over its own and
  // its ancestors' links (the rays it casts added to `rays`): over the
  // leaf, or at `point` on it, where its own element links are evaluated
  // at the point (Lambert's formula) and partly visible ones with rays
  // from the point, from stream `point_index`.
  std::uint64_t corner_interpolants(Corners& corners) const;
  // Whether link i's factors at its receiver's inner points are taken.
  bool takes_inner_factors(std::size_t i) const;
  // What a source element sends to point x (normal `normal`): where its
  // four children's radiosities differ by more than kSourceSpread of the
  // brightest, their mean weighted by their factors at x (each child's
  // own value from its children in turn, kSourceLevels deep), else its
  // own.
  // A link carries F_RS B_S, the source's mean radiosity times the mean
  // factor; where the bright part of S is the near part (the ceiling over
  // the lit floor under the lamp) that misses the covariance of F and B
  // over S: the Cornell box's ceiling came out 0.49% dark, 0.29% with the
  // ancestors' interpolants evaluated this way (the leaves' own links too:
  // 0.26%, for twice the final gather's time; not kept). Now three levels
  // deep in the interpolants, from a spread of 2% (was 10%, one level),
  // and one level in the partly visible links gathered at a leaf or
  // vertex: the ceiling's smooth bias -0.48% -> -0.33%, its RMS 0.94% ->
  // 0.78%; more levels there, or no spread at all, changed nothing more
  // (docs/accuracy.md).
  Rgb source_radiosity(std::uint32_t source, Vec3 x, Vec3 normal, int levels = kSourceLevels) const;
  // Which elements' children spread (spread_), from their radiosity now.
  void mark_spread_sources();
  // The unoccluded factor from x (normal `normal`) to S: far from x (over
  // four times S's size) the point-to-point kernel cos cos A / (pi r^2)
  // at S's centroid, else Lambert's formula.
  static double factor_from_point(Vec3 x, Vec3 normal, const Element& S);
  // An interpolant (values at the inner points) at weights w (inner_weights).
  static Incoming interpolated(const std::array<Incoming, 3>& q, const std::array<double, 3>& w);
  // Every contribution's F scaled by s.
  static Incoming scaled(const Incoming& in, double s);
  // What a leaf gathers through its links and what it sees itself (its
  // direct light and near clusters, with its own rays), the links' share
  // cut where the two overlap (kOverlapTolerance).
  static Incoming without_overlap(const Incoming& links, const Incoming& seen);
  Incoming gather_leaf(std::uint32_t leaf, std::uint64_t& rays, const GatherPoint* point = nullptr,
                       std::uint32_t point_index = 0, GatherTape* tape = nullptr) const;
  // E + rho times the light gathered (leaf_light).
  static Rgb reflected(const Element& leaf, const Incoming& in);

  // The oracle's thresholds, and the smallest element's area, divided by
  // `factor` more for every link that reaches this leaf: those of the leaf
  // and of its ancestors, which cover it. The next refine() splits them
  // down to it and leaves its neighbours' links as they are.
  void emphasize(std::uint32_t leaf, float factor);

  std::vector<std::uint32_t> leaves() const;

  // The leaves normalised in the last gather (final or sweep), and the
  // largest deviation of their factors from 1 before.
  std::size_t normalised_leaves() const { return normalised_leaves_; }
  double normalised_deviation() const { return normalised_deviation_; }
  // Links drop_links_carrying_nothing took out (not in link_count()).
  std::size_t dropped_links() const { return dropped_links_; }

 private:
  // Lengths below this are zero at the scene's scale (the same snap as the
  // facing test's), and unit normals this close are one direction.
  double length_tolerance() const { return 1e-9 * std::sqrt(total_area_); }
  static bool same_normal(Vec3 a, Vec3 b) { return dot(a, b) > 1 - 1e-9; }

  bool facing(std::uint32_t a, std::uint32_t b) const;

  // One cluster of the tree over order_: cluster `index` over order_[begin,
  // end), split at `split` where that lies inside the range.
  struct ClusterRange {
    std::uint32_t index = 0, begin = 0, end = 0, split = 0;
  };
  // Makes the cluster of `range` and, unless it is a leaf cluster (at most
  // four elements), orders its range for its two halves (the median along
  // the longest axis of the centroids' box, or `split`) and returns them.
  std::optional<std::array<ClusterRange, 2>> make_cluster(const ClusterRange& range);
  // The cluster tree over all of order_, split first at `split` (0: none),
  // in depth-first order (clusters_ sized for it: cluster_tree_size).
  void build_clusters(std::uint32_t split);
  // Clusters in build_clusters' tree over `size` elements (no split).
  static std::uint32_t cluster_tree_size(std::uint32_t size);

  // What a link end opens into: an element's four children (the element
  // already subdivided), a cluster's two sub-clusters or its elements.
  std::vector<std::uint32_t> children_of(std::uint32_t node) const;
  // The end a link's split (choose_split's 1: the receiver, 2: the source)
  // opens.
  static std::uint32_t split_end(const Link& l, int split) {
    return split == 1 ? l.receiver : l.source;
  }
  // The pairs a link's split (choose_split's 1, 2 or 3) makes, its ends'
  // children already made.
  void pairs_of_split(const Link& l, int split, std::vector<LinkPair>& out) const;
  bool pair_may_exchange(std::uint32_t r, std::uint32_t s) const;

  double area_of(std::uint32_t node) const;
  Vec3 center_of(std::uint32_t node) const;
  double radius_of(std::uint32_t node) const;
  static double element_radius(const Element& e);  // from its centroid to its farthest corner
  // A point on the node's surfaces and the normal there; a cluster's member
  // is drawn by area from stratum `stratum` of `strata` equal parts of the
  // members' area (in cluster order, so spatially coherent): samples spread
  // over the whole cluster, and a shadow on part of it is seldom missed.
  // `barycentrics` (if given): the point's, of the element's corners 1 and 2.
  // The member of a cluster whose area in cluster order spans fraction t
  // of the cluster's (an element: itself).
  std::uint32_t member_at(std::uint32_t node, double t) const;
  Vec3 surface_point(std::uint32_t node, SampleStream& rng, Vec3& normal, std::uint32_t& element,
                     int stratum, int strata, std::array<double, 2>* barycentrics = nullptr) const;

  // Rays (samples) per link; a cluster receiver spreads what its samples
  // saw over all its members: twice the samples there, so a partial shadow
  // is seldom missed (and the link then refined as partly visible).
  int cluster_link_rays(bool to_cluster) const;

  // Links for the pairs, in parallel; each a function of its pair only.
  HugeVector<Link> make_links(const PairList& pairs);

  // A link with a cluster end: Monte Carlo estimate of the area-to-area
  // factor over the members, F_RS = A_S E[cos_r cos_s V / (pi r^2)] with one
  // point uniform (by area) on each end, at most 1. It needs no isotropic
  // cluster model (a wall's cluster facing the receiver would be four times
  // too dark as A / 4), and members facing away contribute nothing. Only
  // used for ends far apart for their size: choose_split opens near ones.
  // Drawn first (its facing pairs' rays written to from/to), then finished
  // from their visibility (make_links traces several links' together).
  void draw_cluster_link(std::uint32_t r, std::uint32_t s, Vec3* from, Vec3* to,
                         PendingClusterLink& p) const;
  void finish_cluster_link(const PendingClusterLink& p, const std::uint8_t* clear) const;

  // F B of a link: the source element's radiosity, or a source cluster's
  // sampled members' (none where no sample saw the receiver: F = 0).
  Rgb transfer(const Link& l) const;
  // transfer() with the F it applies and the variance of F's estimate:
  // the binomial variance of the visibility between elements, the sample
  // variance of a cluster's Monte Carlo estimate.
  Incoming carried(const Link& l) const;

  // Lambert's formula (exact inner integral) averaged by quadrature over
  // the smaller of the two, and reciprocity A_R F_RS = A_S F_SR: a fixed
  // rule over a large receiver misses how its factor peaks next to a small
  // nearby source (measured: leaf errors of 25-50% in the furnace).
  static double unoccluded_factor(const Element& R, const Element& S);

  // A link between elements into `out`, which must stay put until
  // `packed` is flushed (its rays).
  void make_element_link(std::uint32_t r, std::uint32_t s, PackedVisibility& packed,
                         Link& out) const;

  // Of n rays between stratified points of the two, those no surface
  // blocks; the source's strata in another order (5 is prime to the grid
  // sizes used), so the pairs do not join like parts of the two ends.
  // With `from_point` (a point of R) every ray leaves from there.
  Visibility visible_rays(const Element& R, const Element& S, int n, SampleStream& rng,
                          const Vec3* from_point = nullptr) const;

  // 0: keep; 1: split the receiver; 2: split the source; 3: open a
  // cluster's self-link; -k: keep, and subdivide the receiver k levels
  // (smooth_link_split).
  int choose_split(Link& l) const;

  // The error-based test beside BF refinement (smooth_links.cpp). An
  // unoccluded element link over the threshold whose kernel hardly varies
  // over its ends is kept: the constant transfer errs by at most its
  // power times that variation, and the final gather takes the receiver's
  // leaves through linear interpolants. nullopt: refine as BF says; else
  // 0 or -k (keep; subdivide the receiver k levels, as deep as BF would
  // have split it, so that the output keeps BF's resolution).
  std::optional<int> smooth_link_split(Link& l, const Element& R, const Element& S,
                                       double transported, double threshold) const;
  // The end of an element link the oracle splits: 1 the receiver (the
  // larger, or the only one above min_area), 2 the source, 0 neither.
  static int larger_end(double area_r, double area_s, double min_area) {
    const bool can_r = area_r > min_area, can_s = area_s > min_area;
    if (can_r && (!can_s || area_r >= area_s)) return 1;
    return can_s ? 2 : 0;
  }
  // The smallest area the oracle splits R's links down to (the variation
  // passes' focus lowers it).
  double smallest_area(const Element& R) const { return options_.min_area * total_area_ / R.focus; }
  // The relative spread of the point-to-element factor from X's corners
  // and centroid to Y: (max - min) / the centroid's (infinite where the
  // centroid sees none of Y).
  static double kernel_spread(const Element& X, const Element& Y);
  // The levels BF refinement would split R by before the link R <- S,
  // carrying `transported`, fell under `threshold` (larger_end's end
  // split each time), at most kMaxSmoothLevels.
  static int receiver_levels(const Element& R, const Element& S, double transported,
                             double threshold, double min_area);
  // Subdivides the receivers that `split` marks -k, k levels (every leaf
  // under them), in element order, and clears those marks.
  void subdivide_receivers(const HugeVector<Link>& links, SplitMarks& split);

  // Links with a cluster end open a cluster, never an element: elements are
  // only subdivided for element-to-element links, where the factor is
  // computed exactly. A cluster receives only where it is planar and
  // options_.cluster_receivers asks for it: a cluster facing every way
  // would hand the same light to all its members (measured: Cornell box
  // surfaces 10-16% off the full solve); a planar one keeps a link only
  // where nothing lies in its shaft (shaft_is_clear), as its samples'
  // visibility would be spread over all members (measured: a floor point
  // under a block lit, 50% off, on an adaptive Cornell mesh); other
  // cluster receivers always open. Near pairs open, the larger end first, unless
  // the source is too dim for any factor to matter; far ones by BF
  // refinement as for elements.
  int choose_cluster_split(const Link& l) const;
  // Nothing but the two ends' own members lies in the shaft between the
  // planar cluster `receiver` and `source` (shaft.h): each member then
  // sees the source unoccluded, and a link to the cluster as a whole
  // loses no shadow on part of it (shaft.cpp).
  bool shaft_is_clear(std::uint32_t receiver, std::uint32_t source) const;

  // elements_ grown to `size` (the new elements unwritten), its capacity
  // doubled as often as needed, the old elements copied in parallel.
  void grow_elements(std::size_t size);
  // Element e's four children at elements_[first, first + 4).
  void make_children(std::uint32_t e, std::size_t first);
  // Four children for every element end that `split` opens and that has
  // none, numbered in link order.
  void split_ends(const HugeVector<Link>& links, const SplitMarks& split);

  // Push the gathered radiosity of the ancestors down, set leaves to
  // E + gathered, pull area-weighted means up (HSA91, section 4). An
  // enclosed leaf's light is normalised (normalised_light). `down`: what
  // the ancestors' links gathered.
  Rgb push_pull(std::uint32_t e, const Incoming& down, double& change, double& power);
  // The light a leaf reflects: normalised where enclosed.
  static Rgb leaf_light(const Element& leaf, const Incoming& in);

  // The ambient step (solver.h) on the leaves after a sweep, from their
  // change, then the parents' means again.
  void ambient_step();

  // What the oracle weighs a source by: its brightest channel, or for an
  // enclosed receiver the largest of min(b, |b - H|) over the channels,
  // with H the radiosity the receiver already sees. With each leaf's
  // factors normalised, a link's error at a leaf is dF (B_S - c) for any
  // constant c (the dF add up to 0), so a source as bright as its
  // surroundings needs no refinement: the uniformly lit furnace keeps
  // its top elements whatever rho (at rho = 0.999 BF refinement ran out of
  // memory at 187 M links). For a cluster, over its members' range.
  static double source_weight(const Element& R, const Element& S);
  static double source_weight(const Element& R, double brightest, double darkest);

  // Each cluster's brightest member, for the BF bound of links from it:
  // the leaf clusters from their members, the inner ones from their
  // children, by the subtrees of cluster_tasks_ in parallel.
  void update_brightest();
  void update_cluster_brightness(std::size_t cluster);
  // cluster_tasks_, made once the clusters are built.
  void plan_cluster_tasks();

  const RayCaster& rays_;
  HierarchicalOptions options_;
  std::vector<Cluster> clusters_;
  // The cluster tree cut into subtrees for update_brightest's tasks.
  struct ClusterTasks {
    std::vector<std::uint32_t> subtree_end;  // per cluster: its subtree is [i, subtree_end[i])
    std::vector<std::uint32_t> roots;        // the tasks' subtrees, in order
    std::vector<std::uint32_t> above;        // the clusters in none of them, in order
  } cluster_tasks_;
  std::vector<std::uint32_t> order_;  // top elements in cluster order
  std::vector<std::uint32_t> place_;  // each top element's index in order_
  // Each top patch's element (a ray's hit), or kNoElement (no area).
  static constexpr std::uint32_t kNoElement = 0xffffffffu;
  std::vector<std::uint32_t> element_of_patch_;
  std::vector<double> area_prefix_;  // prefix sums of their areas
  // The cluster-source links' member samples, packed: link l's are
  // samples_[l.samples + k] for k < l.seen.open (the default's element
  // receivers use 1-4 of the 8 a fixed slot held: the classroom's took
  // 258 MB).
  BlockVector<MemberSample> samples_;
  // How many of samples_ the links use (has_samples): counted as links are
  // made and refined, so the compaction's test scans nothing.
  std::size_t live_samples_ = 0;
  HugeVector<Element> elements_;
  HugeVector<Link> links_;
  std::vector<std::size_t> receiver_start_;  // links_[receiver_start_[i], ..[i + 1]) gather into i
  // Per receiver, the sums of its links' factors and of their variance,
  // and the largest variance / F of one link. (One array assigned in
  // parallel: three zeroed on one thread had each grouping's fresh pages
  // faulted in there, issue 17.)
  struct ReceiverFactors {
    double factor, noise, noise_ratio;
  };
  OverwrittenVector<ReceiverFactors> receiver_factors_;
  OverwrittenVector<Rgb> previous_;  // leaves' radiosity before a sweep
  // A sweep's arrays, kept from sweep to sweep (each entry written before
  // it is read): allocated and zeroed on one thread every sweep, the
  // ambient step's per leaf were a third of office2.mgf's sweeps' serial
  // time, and freed they made the next sweep's arrays fault their pages
  // in again. Grown unwritten (OverwrittenVector): zeroed by one thread
  // each time a refinement added leaves, they were office3.mgf's 32 ms.
  struct SweepScratch {
    std::vector<double> top_change, top_power;  // per top element (push-pull)
    OverwrittenVector<double> areas;            // per leaf (the ambient step)
    OverwrittenVector<Rgb> residual, constant_residual, gathered_one;
    OverwrittenVector<std::uint8_t> normalised;
    void resize_leaves(std::size_t n) {
      resize_overwritten(areas, n), resize_overwritten(residual, n);
      resize_overwritten(constant_residual, n), resize_overwritten(gathered_one, n);
      resize_overwritten(normalised, n);
    }
  } scratch_;
  std::vector<std::uint8_t> near_;  // per link, near_link(), during the final gather
  // Per element during the final gather: whether its children's radiosity
  // spreads by more than kSourceSpread of the brightest (source_radiosity).
  std::vector<std::uint8_t> spread_;
  // Per element, its links that are not in its interpolants (gathered per
  // leaf below it): per_leaf_links_[per_leaf_start_[e], ..[e + 1]).
  std::vector<std::size_t> per_leaf_start_;
  // Filled in parallel, its pages first touched there (zeroed on one
  // thread first: office3.mgf's 5 M, 50 ms). check_link_budget: indices
  // under 2^32.
  OverwrittenVector<std::uint32_t> per_leaf_links_;
  // Per leaf during the final gather, its ancestors' links behind its
  // occluders (links_behind_occluders): behind_links_[behind_start_[e], ..[e + 1]).
  std::vector<std::size_t> behind_start_;
  std::vector<std::uint32_t> behind_links_;
  Corners corners_;                            // during the final gather
  std::vector<std::vector<TapeEntry>> tapes_;  // per leaf gathered, between passes
  std::vector<Incoming> top_down_;  // cluster light per top element, during the final gather
  std::size_t normalised_leaves_ = 0;
  std::size_t dropped_links_ = 0;  // drop_links_carrying_nothing's
  double normalised_deviation_ = 0;
  std::size_t top_count_ = 0;
  double total_area_ = 0, emitted_ = 0;
  std::uint64_t rays_cast_ = 0;
  mutable std::atomic<std::uint64_t> recheck_rays_{0};  // counted by choose_split's threads
};

}  // namespace rad::hierarchy_detail
