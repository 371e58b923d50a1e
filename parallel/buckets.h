// Indices grouped by a key: a counting sort, each bucket in index order.
// (The output's rings of patches around each vertex, its patches by leaf,
// the clusters by height.)
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace rad::parallel {

struct Buckets {
  std::vector<std::size_t> start;    // bucket b: items[start[b], start[b + 1])
  std::vector<std::uint32_t> items;  // indices, in index order within a bucket
  std::size_t size(std::size_t b) const { return start[b + 1] - start[b]; }
};

// The indices i in [0, n) by key(i) in [0, buckets).
template <class Key>
Buckets bucket_by(std::size_t n, std::size_t buckets, Key key) {
  Buckets out;
  out.start.assign(buckets + 1, 0);
  for (std::size_t i = 0; i < n; ++i) ++out.start[key(i) + 1];
  for (std::size_t b = 0; b < buckets; ++b) out.start[b + 1] += out.start[b];
  out.items.resize(n);
  std::vector<std::size_t> fill(out.start.begin(), out.start.end() - 1);
  for (std::size_t i = 0; i < n; ++i) out.items[fill[key(i)]++] = static_cast<std::uint32_t>(i);
  return out;
}

}  // namespace rad::parallel
