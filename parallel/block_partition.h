// Partition of items into contiguous blocks of a fixed size after sorting by a
// caller-supplied key (for example a Morton code of patch centroids). The
// partition depends on the keys and the block size only, never on threads.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace rad::parallel {

class BlockPartition {
 public:
  BlockPartition() = default;
  // Items ordered by (key, index), cut into blocks of at most block_size.
  BlockPartition(const std::vector<std::uint64_t>& keys, std::size_t block_size);

  std::size_t block_count() const { return offsets_.empty() ? 0 : offsets_.size() - 1; }
  std::size_t item_count() const { return order_.size(); }
  // Items of block b, in the partition's order.
  const std::uint32_t* block_begin(std::size_t b) const { return order_.data() + offsets_[b]; }
  const std::uint32_t* block_end(std::size_t b) const { return order_.data() + offsets_[b + 1]; }
  const std::vector<std::uint32_t>& order() const { return order_; }

 private:
  std::vector<std::uint32_t> order_;
  std::vector<std::size_t> offsets_;
};

// Interleaves the low 21 bits of three integer coordinates (a Morton code), so
// that sorting by it keeps nearby points together.
std::uint64_t morton_code(std::uint32_t x, std::uint32_t y, std::uint32_t z);

}  // namespace rad::parallel
