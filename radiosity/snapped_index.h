// A map from SnappedKey (leaf_mesh.h) to a value, numbered in the order
// the keys are first inserted: open addressing with linear probing over
// 8-byte slots (a key's index and 32 bits of its hash), the keys and
// values in dense arrays. The output rounds' vertex and point numbering
// runs on one thread; std::unordered_map's node per key (an allocation
// each, 64-70 bytes) made it most of their serial time (office3.mgf:
// about 0.3 s a run).
#pragma once

#include <algorithm>
#include <cstdint>
#include <utility>
#include <vector>

#include "radiosity/leaf_mesh.h"

namespace rad {

template <class Value>
class SnappedIndex {
 public:
  void reserve(std::size_t count) {
    keys_.reserve(count);
    values_.reserve(count);
    std::size_t capacity = 16;
    while (capacity < 2 * count) capacity *= 2;
    if (capacity > slots_.size()) rehash(capacity);
  }

  // The value at `key`, and whether it was absent (then `value` is put
  // there).
  std::pair<Value*, bool> try_emplace(const SnappedKey& key, Value value) {
    if (2 * (keys_.size() + 1) > slots_.size())
      rehash(std::max<std::size_t>(16, 2 * slots_.size()));
    const std::size_t hash = SnappedKeyHash{}(key);
    const auto tag = static_cast<std::uint32_t>(hash >> 32);
    for (std::size_t at = hash & mask();; at = (at + 1) & mask()) {
      const std::uint64_t slot = slots_[at];
      if (slot == kEmpty) {
        slots_[at] = (static_cast<std::uint64_t>(tag) << 32) | keys_.size();
        keys_.push_back(key);
        values_.push_back(value);
        return {&values_.back(), true};
      }
      if (static_cast<std::uint32_t>(slot >> 32) == tag && keys_[slot & kIndex] == key)
        return {&values_[slot & kIndex], false};
    }
  }

  // Null where absent. (Safe from several threads while none inserts.)
  const Value* find(const SnappedKey& key) const {
    if (slots_.empty()) return nullptr;
    const std::size_t hash = SnappedKeyHash{}(key);
    const auto tag = static_cast<std::uint32_t>(hash >> 32);
    for (std::size_t at = hash & mask();; at = (at + 1) & mask()) {
      const std::uint64_t slot = slots_[at];
      if (slot == kEmpty) return nullptr;
      if (static_cast<std::uint32_t>(slot >> 32) == tag && keys_[slot & kIndex] == key)
        return &values_[slot & kIndex];
    }
  }

  std::size_t size() const { return keys_.size(); }

 private:
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};
  static constexpr std::uint64_t kIndex = 0xffffffffu;
  std::size_t mask() const { return slots_.size() - 1; }
  void rehash(std::size_t capacity) {
    slots_.assign(capacity, kEmpty);
    for (std::size_t k = 0; k < keys_.size(); ++k) {
      const std::size_t hash = SnappedKeyHash{}(keys_[k]);
      std::size_t at = hash & mask();
      while (slots_[at] != kEmpty) at = (at + 1) & mask();
      slots_[at] = (static_cast<std::uint64_t>(hash >> 32) << 32) | k;
    }
  }

  std::vector<std::uint64_t> slots_;
  std::vector<SnappedKey> keys_;
  std::vector<Value> values_;
};

}  // namespace rad
