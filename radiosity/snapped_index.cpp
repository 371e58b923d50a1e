#include "radiosity/snapped_index.h"

namespace rad {

ShardedSnappedIndex::Numbered ShardedSnappedIndex::finish(std::size_t n, const std::uint8_t* shard,
                                                          const std::vector<std::uint8_t>& is_first,
                                                          const std::uint32_t* value_at) {
  // The first occurrences, in key order, and their ranks.
  Numbered out{.number = std::vector<std::uint32_t>(n),
               .first = parallel::flagged_indices(is_first, kGrain)};
  const auto rank = std::make_unique_for_overwrite<std::uint32_t[]>(n);
  parallel::for_each_index(out.first.size(), kGrain, [&](std::size_t j) {
    rank[out.first[j]] = static_cast<std::uint32_t>(j);
  });
  // The provisional values replaced by the numbers, shard by shard; then
  // each key's number read from its shard.
  const auto base = static_cast<std::uint32_t>(size_);
  parallel::for_each_index(shards_.size(), 1, [&](std::size_t s) {
    for (std::uint32_t& v : shards_[s].values())
      if (v & kProvisional) v = base + rank[v & ~kProvisional];
  });
  parallel::for_each_index(
      n, kGrain, [&](std::size_t k) { out.number[k] = shards_[shard[k]].values()[value_at[k]]; });
  size_ += out.first.size();
  return out;
}

}  // namespace rad
