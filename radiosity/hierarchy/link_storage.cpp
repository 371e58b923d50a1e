// The hierarchy's link arrays between the refinement's rounds: each
// round's kept links, the grouping by receiver, the member samples'
// compaction and the link budget, all by pieces of the arrays in parallel
// with results that do not depend on the thread count.
#include <algorithm>
#include <array>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

#include <unistd.h>

#include "mesh/input_error.h"
#include "parallel/buckets.h"
#include "parallel/threading.h"
#include "radiosity/hierarchy/hierarchy.h"

namespace rad::hierarchy_detail {

void Hierarchy::keep_unsplit(HugeVector<Link>& links, const SplitMarks& split) {
  // In place, in link order: each chunk packs its kept links to its own
  // front in parallel; then the chunks' blocks move down to their places,
  // in waves whose destinations all lie below their sources (so a wave's
  // blocks move in parallel); the pages past the kept ones go back.
  constexpr std::size_t kGrain = 4096;
  const std::size_t n = links.size(), chunks = (n + kGrain - 1) / kGrain;
  std::vector<std::size_t> start(chunks + 1, 0);
  parallel::for_chunks(n, kGrain, [&](std::size_t begin, std::size_t end) {
    std::size_t at = begin;
    for (std::size_t k = begin; k < end; ++k)
      if (split[k] == 0) links[at++] = links[k];
    start[begin / kGrain + 1] = at - begin;
  });
  for (std::size_t c = 0; c < chunks; ++c) start[c + 1] += start[c];
  for (std::size_t first = 0; first < chunks;) {
    std::size_t last = first + 1;
    while (last < chunks && start[last + 1] <= first * kGrain) ++last;
    parallel::for_each_index(last - first, 1, [&](std::size_t i) {
      const std::size_t c = first + i, count = start[c + 1] - start[c];
      if (start[c] != c * kGrain)
        std::memmove(static_cast<void*>(links.data() + start[c]),
                     static_cast<const void*>(links.data() + c * kGrain), count * sizeof(Link));
    });
    first = last;
  }
  links.resize(start[chunks]);
  release_back(links);
}

namespace {

// The link arrays' concatenation cut every `size` links, into pieces to
// take in parallel, each a list of stretches of the arrays, in order.
using LinkPiece = std::vector<std::pair<Link*, Link*>>;
std::vector<LinkPiece> link_pieces(const std::vector<HugeVector<Link>*>& arrays, std::size_t size) {
  std::vector<LinkPiece> out;
  std::size_t room = 0;  // left in the last piece
  for (HugeVector<Link>* a : arrays)
    for (std::size_t k = 0; k < a->size();) {
      if (room == 0) out.emplace_back(), room = size;
      const std::size_t take = std::min(room, a->size() - k);
      out.back().push_back({a->data() + k, a->data() + k + take});
      k += take;
      room -= take;
    }
  return out;
}
template <class F>
void for_links(const LinkPiece& piece, F&& f) {
  for (const auto& [begin, end] : piece)
    for (Link* l = begin; l != end; ++l) f(*l);
}

}  // namespace

void Hierarchy::compact_samples(LinkRounds& kept, HugeVector<Link>& more) {
  // Drop the member samples of refined links once they are most of them:
  // the live ones counted by pieces in parallel, then copied and
  // renumbered in link order, each piece from its count's offset.
  if (2 * live_samples_ >= samples_.size()) return;
  std::vector<HugeVector<Link>*> all{&links_};
  for (HugeVector<Link>& round : kept) all.push_back(&round);
  all.push_back(&more);
  const std::vector<LinkPiece> pieces = link_pieces(all, std::size_t{1} << 16);
  std::vector<std::size_t> start(pieces.size() + 1, 0);
  parallel::for_each_index(pieces.size(), 1, [&](std::size_t c) {
    for_links(pieces[c], [&](const Link& l) { start[c + 1] += has_samples(l) ? l.seen.open : 0; });
  });
  for (std::size_t c = 0; c < pieces.size(); ++c) start[c + 1] += start[c];
  if (start.back() != live_samples_)
    throw std::logic_error("compact_samples: the links hold " + std::to_string(start.back()) +
                           " samples, " + std::to_string(live_samples_) + " counted");
  BlockVector<MemberSample> compact;
  compact.grow_uninitialized(start.back());  // every entry copied below
  parallel::for_each_index(pieces.size(), 1, [&](std::size_t c) {
    std::size_t at = start[c];
    for_links(pieces[c], [&](Link& l) {
      if (!has_samples(l)) return;
      for (int k = 0; k < l.seen.open; ++k) compact[at + k] = samples_[l.samples + k];
      l.samples = static_cast<std::uint32_t>(at);
      at += l.seen.open;
    });
  });
  samples_.swap(compact);
}

void Hierarchy::append_samples(HugeVector<Link>& links,
                               const OverwrittenVector<std::uint32_t>& slot,
                               const HugeVector<MemberSamples>& drawn) {
  // Counted by chunks in parallel, then each chunk copies its links' runs
  // from its count's offset.
  constexpr std::size_t kGrain = 4096;
  const std::size_t n = links.size();
  auto count = [&](std::size_t k) {
    return slot[k] == kNoSamples ? 0 : static_cast<std::size_t>(drawn[slot[k]].count);
  };
  const std::vector<std::size_t> start =
      parallel::chunk_offsets(n, kGrain, [&](std::size_t begin, std::size_t end) {
        std::size_t sum = 0;
        for (std::size_t k = begin; k < end; ++k) sum += count(k);
        return sum;
      });
  const std::size_t base = samples_.size(), total = start.back();
  // Indices are 32 bits, under the two reserved values (kConfirmedHidden).
  if (base + total >= kConfirmedHidden)
    throw std::length_error("member samples: " + std::to_string(base + total) +
                            " do not fit 32-bit indices");
  samples_.grow_uninitialized(base + total);  // every entry copied below
  parallel::for_chunks(n, kGrain, [&](std::size_t begin, std::size_t end) {
    std::size_t at = base + start[begin / kGrain];
    for (std::size_t k = begin; k < end; ++k) {
      const std::size_t m = count(k);
      if (m == 0) continue;  // (m is the link's seen.open: compact_samples checks the sum)
      for (std::size_t j = 0; j < m; ++j) samples_[at + j] = drawn[slot[k]].at[j];
      links[k].samples = static_cast<std::uint32_t>(at);
      at += m;
    }
  });
  live_samples_ += total;
}

HierarchyMemory Hierarchy::memory() const {
  auto bytes = [](const auto& v) { return v.capacity() * sizeof(v[0]); };
  // links_ by its size: release_back gives the pages past it back.
  return {.links = links_.size() * sizeof(Link) + bytes(receiver_start_) + bytes(receiver_factors_),
          .samples = samples_.size() * sizeof(MemberSample),
          .elements = bytes(elements_),
          .clusters = bytes(clusters_) + bytes(order_) + bytes(place_)};
}

void Hierarchy::check_link_budget(std::size_t deciding, std::size_t new_pairs,
                                  const LinkRounds& kept) const {
  const std::size_t budget = options_.max_link_bytes > 0
                                 ? options_.max_link_bytes
                                 : static_cast<std::size_t>(sysconf(_SC_PHYS_PAGES)) *
                                       static_cast<std::size_t>(sysconf(_SC_PAGESIZE)) * 2 / 5;
  // What is allocated (kept links, the links
  // of this round, member samples) and what the new pairs will take
  // (their links, slots and samples, the pairs themselves), with room for
  // the arrays' doubling growth.
  std::size_t held = links_.capacity() + deciding, count = links_.size();
  // (A kept round's room past its size was given back: keep_unsplit.)
  for (const HugeVector<Link>& round : kept) held += round.size(), count += round.size();
  const std::size_t bytes =
      held * sizeof(Link) + samples_.capacity() * sizeof(MemberSample) +
      2 * new_pairs *
          (sizeof(Link) + sizeof(LinkPair) + sizeof(std::uint32_t) + sizeof(MemberSamples));
  // Link indices are 32 bits wide (the final gather's per-leaf lists, the
  // links behind occluders); a budget that large is only reachable with
  // --max-link-bytes on a machine of over 200 GB.
  constexpr std::size_t kMaxLinks = std::numeric_limits<std::uint32_t>::max();
  if (count + new_pairs > kMaxLinks)
    throw InputError("--epsilon", "the hierarchy needs more than " + std::to_string(kMaxLinks) +
                                      " links: raise --epsilon, or a coarser --max-edge");
  if (bytes > budget)
    throw InputError("--epsilon", "the hierarchy needs more than " + std::to_string(budget >> 20) +
                                      " MB of links (" + std::to_string(count + new_pairs) +
                                      " and growing; " + std::to_string(top_count_) +
                                      " top elements): raise --epsilon, or a coarser --max-edge");
}

namespace {

// Links grouped by receiver slot: `start[r]` the first of slot r's.
// (Its starts, group_starts' and the merge's counts are each assigned in
// parallel before they are read: zeroed on one thread, they were a few
// hundred KB of fresh pages faulted in at every grouping, issue 17.)
struct GroupedLinks {
  HugeVector<Link> links;
  OverwrittenVector<std::size_t> start;
};

// Items [first, last) in runs of about `run_size` by their prefix sums
// `start` (an item with more alone) and at most `max_items` items: the
// runs' bounds, first to last, for a loop of one chunk per run.
std::vector<std::size_t> runs_by_size(const std::vector<std::size_t>& start, std::size_t first,
                                      std::size_t last, std::size_t run_size,
                                      std::size_t max_items) {
  std::vector<std::size_t> runs{first};
  for (std::size_t i = first + 1; i < last; ++i)
    if (start[i] - start[runs.back()] >= run_size || i - runs.back() >= max_items)
      runs.push_back(i);
  runs.push_back(last);
  return runs;
}

// A stable sort of the arrays' concatenation by slot, in two stable
// counting passes (a most-significant-digit radix sort): by buckets of 16
// to 256 slots, pieces of the input in parallel, each with a count
// per bucket; then each bucket by its slots, the buckets in parallel, each
// through a copy of itself. A stable sort has one result, whatever the
// pieces. (One pass by slot needed a count per piece and slot, so few
// pieces that 16 workers could not share its scatter: office3.mgf's
// largest took 138 ms of a 291 ms pass in one of four pieces, issue 17;
// and it scattered into 0.8 M places at once, where these passes write
// into a few hundred, or within a bucket.)
template <class Slot>
GroupedLinks counting_sort(const std::vector<HugeVector<Link>*>& arrays, std::size_t slots,
                           Slot slot) {
  // Pieces of a 64th of the links (4 k to 32 k of them), and buckets as
  // narrow as 16 slots while the pieces' bucket counts stay under 2^18:
  // pieces of 32 k links and buckets of 256 slots made two chunks of each
  // of the Cornell box's first rounds, whose links all go to its 413 top
  // elements (issue 17).
  std::size_t links = 0;
  for (const HugeVector<Link>* a : arrays) links += a->size();
  const std::size_t piece_links =
      std::clamp(links / 64, std::size_t{1} << 12, std::size_t{1} << 15);
  const std::vector<LinkPiece> pieces = link_pieces(arrays, piece_links);
  constexpr std::size_t kCounts = std::size_t{1} << 18, kMaxWidth = 256;
  const std::size_t width =
      std::clamp((slots * pieces.size() + kCounts - 1) / kCounts, std::size_t{16}, kMaxWidth);
  const std::size_t buckets = (slots + width - 1) / width;
  auto bucket = [&](const Link& l) { return slot(l.receiver) / width; };
  std::vector<std::vector<std::size_t>> next(pieces.size());  // each piece's counts, made by it
  parallel::for_each_index(pieces.size(), 1, [&](std::size_t c) {
    next[c].assign(buckets, 0);
    for_links(pieces[c], [&](const Link& l) { ++next[c][bucket(l)]; });
  });
  const std::vector<std::size_t> bucket_start = parallel::piece_places(next, buckets);
  GroupedLinks out{.links = HugeVector<Link>(links),
                   .start = OverwrittenVector<std::size_t>(slots + 1)};
  // The scatter below writes into every bucket's part from every piece,
  // so its first piece faulted nearly every page in (one chunk of 22 ms
  // of a 27 ms loop on office3.mgf, issue 17).
  parallel::first_touch(out.links.data(), links);
  parallel::for_each_index(pieces.size(), 1, [&](std::size_t c) {
    for_links(pieces[c], [&](const Link& l) { out.links[next[c][bucket(l)]++] = l; });
  });
  auto sort_bucket = [&](std::size_t b) {
    const std::size_t first = b * width, count = std::min(slots - first, width);
    Link* const links_of_bucket = out.links.data() + bucket_start[b];
    const std::size_t size = bucket_start[b + 1] - bucket_start[b];
    std::array<std::size_t, kMaxWidth> place;
    std::fill_n(place.begin(), count, 0);
    for (std::size_t k = 0; k < size; ++k) ++place[slot(links_of_bucket[k].receiver) - first];
    std::size_t offset = 0;
    for (std::size_t r = 0; r < count; ++r) {
      out.start[first + r] = bucket_start[b] + offset;
      offset += std::exchange(place[r], offset);
    }
    const std::vector<Link> copy(links_of_bucket, links_of_bucket + size);
    for (const Link& l : copy) links_of_bucket[place[slot(l.receiver) - first]++] = l;
  };
  // Each bucket by its slots, in runs of buckets of about a 64th of the
  // links (a bucket with more alone), at most 4,096 slots a run.
  const std::vector<std::size_t> runs =
      runs_by_size(bucket_start, 0, buckets, std::max<std::size_t>(links / 64, 1024),
                   (4096 + width - 1) / width);
  parallel::for_each_index(runs.size() - 1, 1, [&](std::size_t k) {
    for (std::size_t b = runs[k]; b < runs[k + 1]; ++b) sort_bucket(b);
  });
  out.start[slots] = links;
  return out;
}

// Where each slot's links begin in `links`, already grouped by slot, or
// none (an empty vector) if they are not.
template <class Slot>
OverwrittenVector<std::size_t> group_starts(const HugeVector<Link>& links, std::size_t slots,
                                            Slot slot) {
  const bool grouped =
      parallel::ordered_sum(links.size(), 1 << 14, [&](std::size_t k) {
        return k > 0 && slot(links[k - 1].receiver) > slot(links[k].receiver) ? 1.0 : 0.0;
      }) == 0;
  if (!grouped) return {};
  // Chunks of 256 binary searches: chunks of 4,096 made six chunks of
  // 0.46 ms over the Cornell box's 23 k slots (issue 17).
  OverwrittenVector<std::size_t> start(slots + 1);
  parallel::for_each_index(slots + 1, 256, [&](std::size_t r) {
    start[r] = static_cast<std::size_t>(
        std::partition_point(links.begin(), links.end(),
                             [&](const Link& l) { return slot(l.receiver) < r; }) -
        links.begin());
  });
  return start;
}

}  // namespace

void Hierarchy::group_by_receiver(LinkRounds& kept, SplitMarks& refined) {
  const std::size_t n = elements_.size(), slots = n + clusters_.size();
  auto slot = [n](std::uint32_t r) { return is_cluster(r) ? n + (r & ~kClusterBit) : r; };
  // The round's new links grouped on their own; the links kept from the
  // last pass are grouped already (the first round keeps them in order;
  // only the top level's links without clusters are not), and the two
  // are merged slot by slot, the older first: what one stable sort of
  // them all gives. The merge goes in windows, each window's slots in
  // parallel, and the pages of both inputs a window has read go back to
  // the system before the next: at most the output and the new links are
  // resident together, where a sort of them all held the old links twice
  // (office3.mgf's fourth pass: 13.2 M old links and 0.17 M new, a
  // transient of 265 MB). The links the pass's first round refined are
  // still among the old ones (`refined[k]` not 0) and are left out here.
  std::vector<HugeVector<Link>*> rounds;
  for (HugeVector<Link>& round : kept) rounds.push_back(&round);
  GroupedLinks fresh = counting_sort(rounds, slots, slot);
  // Each round unmapped by a task of its own: one after another, they were
  // 0.1 ms of serial time a grouping on the Cornell box (issue 17).
  parallel::for_each_index(kept.size(), 1,
                           [&](std::size_t k) { HugeVector<Link>().swap(kept[k]); });
  LinkRounds().swap(kept);
  OverwrittenVector<std::size_t> old_start = group_starts(links_, slots, slot);
  if (old_start.empty()) {
    if (!refined.empty()) keep_unsplit(links_, refined);
    SplitMarks().swap(refined);
    GroupedLinks old = counting_sort({&links_}, slots, slot);
    links_.swap(old.links);
    old_start.swap(old.start);
  }
  auto live = [&](std::size_t k) { return refined.empty() || refined[k] == 0; };
  OverwrittenVector<std::size_t> old_live(slots);  // per slot: old links not refined
  parallel::for_each_index(slots, 256, [&](std::size_t r) {
    std::size_t count = 0;
    for (std::size_t k = old_start[r]; k < old_start[r + 1]; ++k) count += live(k) ? 1 : 0;
    old_live[r] = count;
  });
  receiver_start_.resize(slots + 1);
  receiver_start_[0] = 0;
  for (std::size_t r = 0; r < slots; ++r)
    receiver_start_[r + 1] = receiver_start_[r] + old_live[r] + fresh.start[r + 1] - fresh.start[r];
  HugeVector<Link> grouped(receiver_start_[slots]);
  // Windows of a sixteenth of the links, at least 2.6 MB of them: where
  // one window held them all (20 MB windows), a small scene's merge held
  // both inputs and the output at once (office2.mgf at epsilon 1e-3: the
  // refinement's peak 53.4 -> 51.5 MB); windows of 2.6 MB on office3.mgf
  // took 0.3 s more.
  const std::size_t window_links = std::max(std::size_t{1} << 17, receiver_start_[slots] / 16);
  // Each window's slots in parallel, in runs of about a 64th of a window's
  // links (a slot with more alone) and at most kRunSlots slots: in runs of
  // 64 slots, 64 top elements with hundreds of links each made one chunk
  // of 3.8 ms in a window's loop of six (office3.mgf: 60 ms of the merge's
  // 266 ms lost at 16 workers, issue 17); runs of 16 k links made windows
  // of eight chunks (the Cornell box: 82 loops losing 0.4 ms each).
  const std::size_t run_links = std::max<std::size_t>(window_links / 64, 1024);
  constexpr std::size_t kRunSlots = 4096;
  constexpr std::size_t kReleaseLinks = (std::size_t{16} << 20) / sizeof(Link);
  std::size_t released = 0;
  for (std::size_t first = 0; first < slots;) {
    // The window ends at the first slot a window's links past its start.
    const std::size_t last = static_cast<std::size_t>(
        std::partition_point(
            receiver_start_.begin() + static_cast<std::ptrdiff_t>(first) + 1,
            receiver_start_.begin() + static_cast<std::ptrdiff_t>(slots),
            [&](std::size_t at) { return at - receiver_start_[first] < window_links; }) -
        receiver_start_.begin());
    const std::vector<std::size_t> runs =
        runs_by_size(receiver_start_, first, last, run_links, kRunSlots);
    parallel::for_each_index(runs.size() - 1, 1, [&](std::size_t k) {
      for (std::size_t r = runs[k]; r < runs[k + 1]; ++r) {
        Link* out = grouped.data() + receiver_start_[r];
        for (std::size_t i = old_start[r]; i < old_start[r + 1]; ++i)
          if (live(i)) *out++ = links_[i];
        std::copy(fresh.links.data() + fresh.start[r], fresh.links.data() + fresh.start[r + 1],
                  out);
      }
    });
    // The fronts read go back by at least kReleaseLinks at a time (and not
    // after the last window, whose arrays are freed next): a madvise per
    // window and array was 1.8 ms of the Cornell box's serial grouping.
    if (last < slots && old_start[last] + fresh.start[last] >= released + kReleaseLinks) {
      release_front(links_, old_start[last]);
      release_front(fresh.links, fresh.start[last]);
      released = old_start[last] + fresh.start[last];
    }
    first = last;
  }
  links_.swap(grouped);
  sum_receiver_factors();
}

std::size_t Hierarchy::drop_links_carrying_nothing() {
  // On office2.mgf 3.1 M of its 7.1 M links are from source clusters whose
  // member samples all came out hidden (a room's receivers linked to the
  // rooms behind its walls) and 0.7 M element links whose carried rays
  // all hit: they stay through the refinement, which may still open them
  // at a finer epsilon, and go here. (Hanrahan, Salzman & Aupperle 1991
  // make no link where the visibility is 0.)
  SplitMarks drop(links_.size());  // each entry assigned below
  parallel::for_each_index(links_.size(), 4096, [&](std::size_t i) {
    const Link& l = links_[i];
    // An element link whose rays saw its source is evaluated again at the
    // output's points, where its factor may not be its receiver's mean 0.
    const bool carries = is_cluster_link(l) ? l.form_factor > 0 : visible_fraction(l) > 0;
    // A near source cluster wholly behind the receiver's plane is left
    // out of every leaf's near sources too (gather_leaf): office3.mgf
    // 0.67 M of its 5.2 M near cluster links.
    const std::uint8_t kinds = gather_kinds(l);
    const bool behind = kinds == kGatherNearCluster &&
                        wholly_behind(elements_[l.receiver], clusters_[l.source & ~kClusterBit]);
    drop[i] = !carries && (kinds == 0 || behind) && !partly_visible(l) && !occludes(l);
  });
  const std::size_t slots = receiver_start_.size() - 1;
  std::vector<std::size_t> kept(slots, 0);
  parallel::for_each_index(slots, 256, [&](std::size_t r) {
    for (std::size_t i = receiver_start_[r]; i < receiver_start_[r + 1]; ++i) kept[r] += !drop[i];
  });
  const std::size_t before = links_.size();
  keep_unsplit(links_, drop);
  for (std::size_t r = 0; r < slots; ++r) receiver_start_[r + 1] = receiver_start_[r] + kept[r];
  return before - links_.size();
}

LinkCensus Hierarchy::link_census() const {
  const double threshold = options_.epsilon * emitted_;
  if (!(threshold > 0)) return {};
  constexpr std::size_t kGrain = 16384;
  const std::vector<LinkCensus> chunks = parallel::per_chunk<LinkCensus>(
      links_.size(), kGrain, [&](std::size_t begin, std::size_t end) {
        LinkCensus c;
        for (std::size_t i = begin; i < end; ++i) {
          const Link& l = links_[i];
          const double carried = area_of(l.receiver) * transfer(l).max() / threshold;
          c.carried_thresholds += carried;
          c.under_an_eighth += carried < 0.125 ? 1 : 0;
        }
        return c;
      });
  LinkCensus total;  // in chunk order: the same sum for any thread count
  for (const LinkCensus& c : chunks) {
    total.carried_thresholds += c.carried_thresholds;
    total.under_an_eighth += c.under_an_eighth;
  }
  return total;
}

}  // namespace rad::hierarchy_detail
