// The output rounds' map from snapped positions to their numbers
// (radiosity/snapped_index.h), against std::map.
#include "radiosity/snapped_index.h"

#include <gtest/gtest.h>

#include <map>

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

}  // namespace
}  // namespace rad
