#include "parallel/block_partition.h"

#include <algorithm>
#include <numeric>

namespace rad::parallel {

BlockPartition::BlockPartition(const std::vector<std::uint64_t>& keys, std::size_t block_size) {
  block_size = std::max<std::size_t>(block_size, 1);
  order_.resize(keys.size());
  std::iota(order_.begin(), order_.end(), 0u);
  std::stable_sort(order_.begin(), order_.end(),
                   [&](std::uint32_t a, std::uint32_t b) { return keys[a] < keys[b]; });
  offsets_.push_back(0);
  for (std::size_t start = 0; start < order_.size(); start += block_size) {
    offsets_.push_back(std::min(order_.size(), start + block_size));
  }
}

namespace {
std::uint64_t spread_bits(std::uint32_t v) {
  std::uint64_t x = v & 0x1fffff;
  x = (x | x << 32) & 0x1f00000000ffffULL;
  x = (x | x << 16) & 0x1f0000ff0000ffULL;
  x = (x | x << 8) & 0x100f00f00f00f00fULL;
  x = (x | x << 4) & 0x10c30c30c30c30c3ULL;
  x = (x | x << 2) & 0x1249249249249249ULL;
  return x;
}
}  // namespace

std::uint64_t morton_code(std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  return spread_bits(x) | spread_bits(y) << 1 | spread_bits(z) << 2;
}

}  // namespace rad::parallel
