// The hierarchy's link arrays between the refinement's rounds: each
// round's kept links, the grouping by receiver, the member samples'
// compaction and the link budget, all by pieces of the arrays in parallel
// with results that do not depend on the thread count.
#include <algorithm>
#include <stdexcept>
#include <string>
#include <utility>

#include <unistd.h>

#include "mesh/input_error.h"
#include "parallel/threading.h"
#include "radiosity/hierarchy/hierarchy.h"

namespace rad::hierarchy_detail {

HugeVector<Link> Hierarchy::kept_links(const HugeVector<Link>& deciding,
                                       const HugeVector<std::int8_t>& split) {
  // Counted, then copied, by fixed chunks in parallel: in link order.
  constexpr std::size_t kGrain = 4096;
  const std::size_t chunks = (deciding.size() + kGrain - 1) / kGrain;
  std::vector<std::size_t> start(chunks + 1, 0);
  parallel::for_chunks(deciding.size(), kGrain, [&](std::size_t begin, std::size_t end) {
    start[begin / kGrain + 1] = static_cast<std::size_t>(
        std::count(split.begin() + static_cast<std::ptrdiff_t>(begin),
                   split.begin() + static_cast<std::ptrdiff_t>(end), std::int8_t{0}));
  });
  for (std::size_t c = 0; c < chunks; ++c) start[c + 1] += start[c];
  HugeVector<Link> kept(start.back());
  parallel::for_chunks(deciding.size(), kGrain, [&](std::size_t begin, std::size_t end) {
    std::size_t at = start[begin / kGrain];
    for (std::size_t k = begin; k < end; ++k)
      if (split[k] == 0) kept[at++] = deciding[k];
  });
  return kept;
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
    for_links(pieces[c], [&](const Link& l) { start[c + 1] += has_samples(l) ? 1 : 0; });
  });
  for (std::size_t c = 0; c < pieces.size(); ++c) start[c + 1] += start[c];
  if (start.back() != live_samples_)
    throw std::logic_error("compact_samples: " + std::to_string(start.back()) +
                           " links hold samples, " + std::to_string(live_samples_) + " counted");
  BlockVector<MemberSamples> compact;
  compact.grow_uninitialized(start.back());  // every slot copied below
  parallel::for_each_index(pieces.size(), 1, [&](std::size_t c) {
    std::size_t at = start[c];
    for_links(pieces[c], [&](Link& l) {
      if (!has_samples(l)) return;
      compact[at] = samples_[l.samples];
      l.samples = static_cast<std::uint32_t>(at++);
    });
  });
  samples_.swap(compact);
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
  for (const HugeVector<Link>& round : kept) held += round.capacity(), count += round.size();
  const std::size_t bytes = held * sizeof(Link) + samples_.capacity() * sizeof(MemberSamples) +
                            2 * new_pairs *
                                (sizeof(Link) + sizeof(std::pair<std::uint32_t, std::uint32_t>) +
                                 sizeof(std::uint32_t) + sizeof(MemberSamples));
  if (bytes > budget)
    throw InputError("--epsilon", "the hierarchy needs more than " + std::to_string(budget >> 20) +
                                      " MB of links (" + std::to_string(count + new_pairs) +
                                      " and growing; " + std::to_string(top_count_) +
                                      " top elements): raise --epsilon, or a coarser --max-edge");
}

void Hierarchy::group_by_receiver(LinkRounds& kept) {
  const std::size_t n = elements_.size(), receivers = n + clusters_.size();
  auto slot = [n](std::uint32_t r) { return is_cluster(r) ? n + (r & ~kClusterBit) : r; };
  // A stable counting sort by receiver, its counting and its scattering
  // by pieces of the arrays in parallel: a stable sort has one result, so
  // the pieces (a few per thread, each with a count per receiver) may
  // follow the thread count.
  std::vector<HugeVector<Link>*> arrays{&links_};
  std::size_t links = links_.size();
  for (HugeVector<Link>& round : kept) arrays.push_back(&round), links += round.size();
  const std::size_t wanted = std::clamp<std::size_t>(
      links / (std::size_t{1} << 16), 1,
      std::min<std::size_t>(8, 2 * static_cast<std::size_t>(parallel::active_threads())));
  const std::vector<LinkPiece> pieces =
      link_pieces(arrays, std::max<std::size_t>(1, (links + wanted - 1) / wanted));
  std::vector<std::vector<std::size_t>> next(pieces.size(), std::vector<std::size_t>(receivers, 0));
  parallel::for_each_index(pieces.size(), 1, [&](std::size_t c) {
    for_links(pieces[c], [&](const Link& l) { ++next[c][slot(l.receiver)]; });
  });
  // Piece c's links of receiver r go after the earlier pieces' of r.
  receiver_start_.assign(receivers + 1, 0);
  std::size_t at = 0;
  for (std::size_t r = 0; r < receivers; ++r) {
    receiver_start_[r] = at;
    for (std::vector<std::size_t>& count : next) at += std::exchange(count[r], at);
  }
  receiver_start_[receivers] = at;
  HugeVector<Link> grouped(links);
  parallel::for_each_index(pieces.size(), 1, [&](std::size_t c) {
    for_links(pieces[c], [&](const Link& l) { grouped[next[c][slot(l.receiver)]++] = l; });
  });
  // The ungrouped arrays (with the first round's room) go: kept for the
  // next pass they sat beside that pass's new links at the refinement's
  // peak (corridor.mgf: 7.8 M links, 156 MB).
  links_.swap(grouped);
  LinkRounds().swap(kept);
  sum_receiver_factors();
}

}  // namespace rad::hierarchy_detail
