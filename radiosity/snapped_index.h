// A map from SnappedKey (leaf_mesh.h) to a value, numbered in the order
// the keys are first inserted: open addressing with linear probing over
// 8-byte slots (a key's index and 32 bits of its hash), the keys and
// values in dense arrays: std::unordered_map's node per key (an
// allocation each, 64-70 bytes) had made the output rounds' numbering
// most of their serial time (office3.mgf: about 0.3 s a run). The rounds
// now number through ShardedSnappedIndex, below, a SnappedIndex per shard.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "parallel/buckets.h"
#include "parallel/threading.h"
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
    return try_emplace(key, value, SnappedKeyHash{}(key));
  }
  // The same with the key's hash given (SnappedKeyHash).
  std::pair<Value*, bool> try_emplace(const SnappedKey& key, Value value, std::size_t hash) {
    if (2 * (keys_.size() + 1) > slots_.size())
      rehash(std::max<std::size_t>(16, 2 * slots_.size()));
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
  const Value* find(const SnappedKey& key) const { return find(key, SnappedKeyHash{}(key)); }
  const Value* find(const SnappedKey& key, std::size_t hash) const {
    if (slots_.empty()) return nullptr;
    const auto tag = static_cast<std::uint32_t>(hash >> 32);
    for (std::size_t at = hash & mask();; at = (at + 1) & mask()) {
      const std::uint64_t slot = slots_[at];
      if (slot == kEmpty) return nullptr;
      if (static_cast<std::uint32_t>(slot >> 32) == tag && keys_[slot & kIndex] == key)
        return &values_[slot & kIndex];
    }
  }

  std::size_t size() const { return keys_.size(); }
  // The values in order of first insertion.
  std::vector<Value>& values() { return values_; }
  const std::vector<Value>& values() const { return values_; }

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

// Keys numbered in bulk: the same numbers as try_emplace of each key in
// turn into one SnappedIndex (a new key takes the next number, in order of
// first occurrence), with the work in parallel. The keys are split by
// their hash's top bits into shards, each shard's keys met in order by one
// task; a new key's number is then its first occurrence's rank among all
// the first occurrences. No atomics: every slot has one writer. (The
// output rounds' vertex and point numbering had been serial, 0.2 s each
// on office3.mgf; a shared table with a compare-and-swap per key had made
// the Cornell box's numbering slower on two threads, 78 -> 107 ms.)
class ShardedSnappedIndex {
 public:
  struct Numbered {
    std::vector<std::uint32_t> number;  // per key
    std::vector<std::uint32_t> first;   // the new keys' first occurrences, in order
  };
  // Keys key_of(0), ..., key_of(n - 1) (each computed where needed, not
  // stored): those already in keep their numbers; new ones are numbered
  // from size().
  template <class KeyOf>
  Numbered number(std::size_t n, KeyOf key_of);
  // Null where absent. (Safe from several threads while none numbers.)
  const std::uint32_t* find(const SnappedKey& key) const {
    const std::size_t hash = SnappedKeyHash{}(key);
    return shards_[shard_of(hash)].find(key, hash);
  }
  std::size_t size() const { return size_; }

 private:
  static constexpr int kShardBits = 6;
  static constexpr std::size_t kGrain = 4096;
  static constexpr std::uint32_t kProvisional = 0x80000000u;
  static std::size_t shard_of(std::size_t hash) { return hash >> (64 - kShardBits); }
  // The steps after the shards' inserts (snapped_index.cpp): the first
  // occurrences ranked and the provisional values replaced by numbers.
  Numbered finish(std::size_t n, const std::uint8_t* shard,
                  const std::vector<std::uint8_t>& is_first, const std::uint32_t* value_at);
  std::array<SnappedIndex<std::uint32_t>, std::size_t{1} << kShardBits> shards_;
  std::size_t size_ = 0;
};

template <class KeyOf>
ShardedSnappedIndex::Numbered ShardedSnappedIndex::number(std::size_t n, KeyOf key_of) {
  // Each key's shard, then the keys by shard, each shard's in key order.
  // (The scratch arrays uninitialised: each slot is written once, in
  // parallel, so their pages are first touched there, not zeroed by one
  // thread.)
  const auto shard = std::make_unique_for_overwrite<std::uint8_t[]>(n);
  std::vector<std::uint8_t> is_first(n);
  parallel::for_each_index(n, kGrain, [&](std::size_t k) {
    shard[k] = static_cast<std::uint8_t>(shard_of(SnappedKeyHash{}(key_of(k))));
  });
  const parallel::Buckets by_shard =
      parallel::bucket_by(n, shards_.size(), [&](std::size_t k) { return shard[k]; });
  // Per shard, its keys in order: a new one takes its first occurrence,
  // marked, as a provisional value; every key notes where its value is.
  const auto value_at = std::make_unique_for_overwrite<std::uint32_t[]>(n);
  parallel::for_each_index(shards_.size(), 1, [&](std::size_t s) {
    SnappedIndex<std::uint32_t>& index = shards_[s];
    index.reserve(index.size() + by_shard.size(s));  // at most all of them new
    for (std::size_t j = by_shard.start[s]; j < by_shard.start[s + 1]; ++j) {
      const std::uint32_t k = by_shard.items[j];
      const SnappedKey key = key_of(k);
      const auto [value, inserted] =
          index.try_emplace(key, kProvisional | k, SnappedKeyHash{}(key));
      if (inserted) is_first[k] = 1;
      value_at[k] = static_cast<std::uint32_t>(value - index.values().data());
    }
  });
  return finish(n, shard.get(), is_first, value_at.get());
}

}  // namespace rad
