// Indices grouped by a key: a counting sort, each bucket in index order.
// (The output's rings of patches around each vertex, its patches by leaf,
// the clusters by height, the point numbering's shards.)
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "parallel/huge_pages.h"
#include "parallel/threading.h"

namespace rad::parallel {

// Both arrays are assigned in full by bucket_by, in its parallel loops on
// large inputs (not zeroed on one thread first, issue 17).
struct Buckets {
  OverwrittenVector<std::size_t> start;    // bucket b: items[start[b], start[b + 1])
  OverwrittenVector<std::uint32_t> items;  // indices, in index order within a bucket
  std::size_t size(std::size_t b) const { return start[b + 1] - start[b]; }
};

// A stable counting sort's placing step over pieces of its input: each
// piece's count of each group (counts[c][g]) made, in place, into the
// piece's first place for its items of that group (a group's items in
// piece order, each piece's after the earlier pieces'). Returns where
// each group starts, and the total last.
inline std::vector<std::size_t> piece_places(std::vector<std::vector<std::size_t>>& counts,
                                             std::size_t groups) {
  std::vector<std::size_t> start(groups + 1);
  std::size_t at = 0;
  for (std::size_t g = 0; g < groups; ++g) {
    start[g] = at;
    for (std::vector<std::size_t>& count : counts) at += std::exchange(count[g], at);
  }
  start[groups] = at;
  return start;
}

// The indices i in [0, n) by key(i) in [0, buckets); key must be safe to
// call from several threads. Large inputs in two stable counting passes
// in parallel (a most-significant-digit radix sort): by groups of
// kGroupKeys keys, pieces of the indices in parallel, each with a count
// per group; then each group by its keys, the groups in parallel. A stable
// sort has one result, the serial pass's. (One pass on one thread was
// most of the output's serial time in its vertex rings, patches by leaf
// and point numbering: office3.mgf, issue 17.)
template <class Key>
Buckets bucket_by(std::size_t n, std::size_t buckets, Key key) {
  constexpr std::size_t kSerialBelow = std::size_t{1} << 15, kPiece = std::size_t{1} << 14,
                        kGroupKeys = 256;
  Buckets out;
  if (n < kSerialBelow) {
    out.start.assign(buckets + 1, 0);
    for (std::size_t i = 0; i < n; ++i) ++out.start[key(i) + 1];
    for (std::size_t b = 0; b < buckets; ++b) out.start[b + 1] += out.start[b];
    out.items.resize(n);
    std::vector<std::size_t> fill(out.start.begin(), out.start.end() - 1);
    for (std::size_t i = 0; i < n; ++i) out.items[fill[key(i)]++] = static_cast<std::uint32_t>(i);
    return out;
  }
  const std::size_t groups = (buckets + kGroupKeys - 1) / kGroupKeys;
  std::vector<std::vector<std::size_t>> next =
      per_chunk<std::vector<std::size_t>>(n, kPiece, [&](std::size_t begin, std::size_t end) {
        std::vector<std::size_t> count(groups, 0);
        for (std::size_t i = begin; i < end; ++i) ++count[key(i) / kGroupKeys];
        return count;
      });
  const std::vector<std::size_t> group_start = piece_places(next, groups);
  const auto by_group = std::make_unique_for_overwrite<std::uint32_t[]>(n);
  // Every piece scatters into every group's part, so the first piece
  // faulted nearly every fresh page in (one 0.7 ms chunk of eight, issue
  // 17): the pages are touched in parallel first.
  first_touch(by_group.get(), n);
  for_chunks(n, kPiece, [&](std::size_t begin, std::size_t end) {
    std::vector<std::size_t>& place = next[begin / kPiece];
    for (std::size_t i = begin; i < end; ++i)
      by_group[place[key(i) / kGroupKeys]++] = static_cast<std::uint32_t>(i);
  });
  out.start.resize(buckets + 1);
  out.items.resize(n);
  for_each_index(groups, 1, [&](std::size_t g) {
    const std::size_t first = g * kGroupKeys, keys = std::min(buckets - first, kGroupKeys);
    std::array<std::size_t, kGroupKeys> place{};
    for (std::size_t j = group_start[g]; j < group_start[g + 1]; ++j)
      ++place[key(by_group[j]) - first];
    std::size_t offset = group_start[g];
    for (std::size_t b = 0; b < keys; ++b) {
      out.start[first + b] = offset;
      offset += std::exchange(place[b], offset);
    }
    for (std::size_t j = group_start[g]; j < group_start[g + 1]; ++j)
      out.items[place[key(by_group[j]) - first]++] = by_group[j];
  });
  out.start[buckets] = n;
  return out;
}

}  // namespace rad::parallel
