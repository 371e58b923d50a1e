// The output rounds' map from snapped positions to their numbers
// (radiosity/snapped_index.h), against std::map.
#include "radiosity/snapped_index.h"

#include <gtest/gtest.h>

#include <map>

#include "parallel/threading.h"
#include "radiosity/sampling.h"

namespace rad {
namespace {

TEST(SnappedIndex, NumbersKeysInTheOrderFirstMetAndFindsThemAfterGrowing) {
  // 20,000 draws of 5,000 keys (collisions in the low bits of the hash
  // included: the positions differ by one grid step), past several
  // rehashes from no reserve.
  SnappedIndex<std::uint32_t> index;
  std::map<SnappedKey, std::uint32_t> expected;
  SampleStream rng(3, 1);
  for (int k = 0; k < 20000; ++k) {
    const auto n = static_cast<long long>(rng.next() * 5000);
    const SnappedKey key{static_cast<std::uint32_t>(n % 7), {n, -n, n / 3}};
    const auto next = static_cast<std::uint32_t>(expected.size());
    const bool fresh = expected.try_emplace(key, next).second;
    const auto [value, inserted] = index.try_emplace(key, next);
    ASSERT_EQ(inserted, fresh) << k;
    ASSERT_EQ(*value, expected.at(key)) << k;
  }
  EXPECT_EQ(index.size(), expected.size());
  for (const auto& [key, value] : expected) {
    const std::uint32_t* found = index.find(key);
    ASSERT_NE(found, nullptr);
    EXPECT_EQ(*found, value);
  }
  EXPECT_EQ(index.find({0, {5001, 0, 0}}), nullptr);
  EXPECT_EQ(SnappedIndex<int>().find({0, {0, 0, 0}}), nullptr);
}

// The bulk numbering gives the numbers of try_emplace key by key (the
// first occurrences in order), across two calls (the second's keys partly
// known), on any thread count.
TEST(ShardedSnappedIndex, NumbersAsOneKeyAtATimeWouldOnAnyThreadCount) {
  SampleStream rng(5, 2);
  std::vector<std::vector<SnappedKey>> calls(2);
  for (int c = 0; c < 2; ++c)
    for (int k = 0; k < 30000; ++k) {
      const auto n = static_cast<long long>(rng.next() * 12000);
      calls[c].push_back({static_cast<std::uint32_t>(n % 5), {n, n / 7, -n}});
    }
  SnappedIndex<std::uint32_t> serial;
  std::vector<std::vector<std::uint32_t>> expected(2), expected_first(2);
  for (int c = 0; c < 2; ++c)
    for (std::uint32_t k = 0; k < calls[c].size(); ++k) {
      const auto [value, inserted] =
          serial.try_emplace(calls[c][k], static_cast<std::uint32_t>(serial.size()));
      expected[c].push_back(*value);
      if (inserted) expected_first[c].push_back(k);
    }
  ASSERT_GT(expected_first[1].size(), 0u);
  ASSERT_LT(expected_first[1].size(), calls[1].size() / 2);  // most of the second call known
  for (const int threads : {1, 2, 16}) {
    const parallel::ThreadLimit limit(threads);
    ShardedSnappedIndex index;
    for (int c = 0; c < 2; ++c) {
      const ShardedSnappedIndex::Numbered got =
          index.number(calls[c].size(), [&](std::size_t k) { return calls[c][k]; });
      EXPECT_EQ(got.number, expected[c]) << threads << " threads, call " << c;
      EXPECT_EQ(got.first, expected_first[c]) << threads << " threads, call " << c;
    }
    EXPECT_EQ(index.size(), serial.size());
    for (const SnappedKey& key : calls[1]) {
      const std::uint32_t* found = index.find(key);
      ASSERT_NE(found, nullptr);
      EXPECT_EQ(*found, *serial.find(key));
    }
    EXPECT_EQ(index.find({0, {12001, 0, 0}}), nullptr);
  }
}

}  // namespace
}  // namespace rad
