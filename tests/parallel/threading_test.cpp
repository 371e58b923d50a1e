#include "parallel/threading.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <numeric>
#include <string>

#include "parallel/block_partition.h"
#include "parallel/buckets.h"
#include "parallel/huge_pages.h"
#include "parallel/schedule.h"
#include "parallel/sort.h"
#include "parallel/trace.h"

namespace rad::parallel {
namespace {

TEST(Threading, ForChunksVisitsEveryIndexOnce) {
  for (std::size_t n : {0u, 1u, 7u, 1000u, 1023u}) {
    std::vector<std::atomic<int>> hits(n);
    for_chunks(n, 16, [&](std::size_t b, std::size_t e) {
      EXPECT_LE(e - b, 16u);
      for (std::size_t i = b; i < e; ++i) hits[i]++;
    });
    for (std::size_t i = 0; i < n; ++i) EXPECT_EQ(hits[i].load(), 1) << i;
  }
}

// The trace records each chunk once, under the stage it ran in, inside
// that stage's span; nothing while it is off.
TEST(Trace, RecordsEveryChunkUnderItsStage) {
  EXPECT_TRUE(stop_trace().events.empty());  // not started: nothing
  start_trace();
  trace_stage("first");
  std::atomic<long> sink{0};
  for_chunks(1000, 10, [&](std::size_t b, std::size_t e) {
    long local = 0;
    for (std::size_t i = b; i < e; ++i) local += static_cast<long>(i * i % 7);
    sink += local;
  });
  trace_stage("second");
  {
    const TraceSpan step("a step");
    for_chunks(35, 8, [&](std::size_t b, std::size_t e) { sink += static_cast<long>(e - b); });
  }
  const TraceLog log = stop_trace();
  EXPECT_FALSE(tracing());
  std::map<std::string, std::pair<std::int64_t, std::int64_t>> span;  // stage: begin, end
  std::map<std::string, int> chunks;
  for (const TraceEvent& e : log.events) {
    ASSERT_LT(e.stage, log.stages.size());
    EXPECT_LE(e.begin_ns, e.end_ns);
    if (e.worker == kStageWorker) span[log.stages[e.stage]] = {e.begin_ns, e.end_ns};
  }
  // The step: once, named, under its stage, around the loop it held.
  int steps = 0;
  for (const TraceEvent& e : log.events) {
    if (e.worker != kSpanWorker) continue;
    ++steps;
    ASSERT_LT(e.name, log.names.size());
    EXPECT_EQ(log.names[e.name], "a step");
    EXPECT_EQ(log.stages[e.stage], "second");
    EXPECT_GE(e.begin_ns, span.at("second").first);
    EXPECT_LE(e.end_ns, span.at("second").second);
    for (const TraceEvent& c : log.events)
      if (c.worker >= 0 && log.stages[c.stage] == "second") {
        EXPECT_GE(c.begin_ns, e.begin_ns);
        EXPECT_LE(c.end_ns, e.end_ns);
      }
  }
  EXPECT_EQ(steps, 1);
  for (const TraceEvent& e : log.events) {
    if (e.worker < 0) continue;
    const std::string& stage = log.stages[e.stage];
    ++chunks[stage];
    EXPECT_GE(e.begin_ns, span.at(stage).first) << stage;
    EXPECT_LE(e.end_ns, span.at(stage).second) << stage;
  }
  EXPECT_EQ(chunks["first"], 100);
  EXPECT_EQ(chunks["second"], 5);
  EXPECT_EQ(span.count("start"), 1u);  // before the first stage
  // Off again: a loop records nothing.
  for_chunks(100, 10, [](std::size_t, std::size_t) {});
  EXPECT_TRUE(stop_trace().events.empty());
}

// The greedy schedule against hand-made cases: a perfectly parallel loop,
// a loop with one long chunk, and a stage that is a serial part and a loop.
// bucket_by on inputs large enough for its two parallel passes, against
// a stable sort of the indices by key, on 1 and 2 threads: skewed keys
// (most in a few buckets, which stretch over several key groups) and
// keys past the last full group.
TEST(Buckets, LargeInputsMatchAStableSortOnAnyThreadCount) {
  for (const std::size_t buckets : {std::size_t{3}, std::size_t{1000}, std::size_t{70001}}) {
    const std::size_t n = 200'003;
    std::vector<std::uint32_t> key(n);
    std::uint64_t x = 88172645463325252ull;
    for (std::size_t i = 0; i < n; ++i) {
      x ^= x << 13, x ^= x >> 7, x ^= x << 17;  // xorshift64
      key[i] = static_cast<std::uint32_t>(
          x % 8 == 0 ? x % buckets : (x >> 8) % std::min<std::size_t>(buckets, 5) * (buckets / 5));
    }
    std::vector<std::uint32_t> expected(n);
    std::iota(expected.begin(), expected.end(), 0u);
    std::ranges::stable_sort(expected,
                             [&](std::uint32_t a, std::uint32_t b) { return key[a] < key[b]; });
    for (int threads : {1, 2}) {
      const ThreadLimit limit(threads);
      const Buckets b = bucket_by(n, buckets, [&](std::size_t i) { return key[i]; });
      ASSERT_EQ(b.items.size(), n);
      EXPECT_TRUE(std::ranges::equal(b.items, expected)) << buckets << " buckets, " << threads;
      ASSERT_EQ(b.start.size(), buckets + 1);
      for (std::size_t k = 0; k < buckets; ++k) {
        const auto first =
            std::ranges::lower_bound(expected, k, {}, [&](std::uint32_t i) { return key[i]; });
        ASSERT_EQ(b.start[k], static_cast<std::size_t>(first - expected.begin())) << k;
      }
      EXPECT_EQ(b.start[buckets], n);
    }
  }
}

// parallel::sort against std::sort on sizes around its block and merge
// boundaries, with many equal keys, on 1 and 2 threads.
TEST(Sort, MatchesStdSortOnAnyThreadCount) {
  for (const std::size_t n : {std::size_t{5}, std::size_t{8193}, std::size_t{12'289},
                              std::size_t{32769}, std::size_t{100'000}, std::size_t{262'145}}) {
    std::vector<std::pair<int, int>> v(n);
    std::uint64_t x = 0x9e3779b97f4a7c15ull;
    for (auto& e : v) {
      x ^= x << 13, x ^= x >> 7, x ^= x << 17;  // xorshift64
      e = {static_cast<int>(x % 1000), static_cast<int>((x >> 20) % 7)};
    }
    std::vector<std::pair<int, int>> expected = v;
    std::ranges::sort(expected);
    for (int threads : {1, 2}) {
      const ThreadLimit limit(threads);
      std::vector<std::pair<int, int>> got = v;
      parallel::sort(got);
      EXPECT_EQ(got, expected) << n << " elements, " << threads << " threads";
    }
  }
}

// per_chunk: each fixed chunk's part, in chunk order, on any thread count.
TEST(PerChunk, PartsComeInChunkOrder) {
  for (int threads : {1, 2}) {
    const ThreadLimit limit(threads);
    const auto parts = per_chunk<std::pair<std::size_t, std::size_t>>(
        10'001, 1000, [](std::size_t begin, std::size_t end) {
          return std::pair{begin, end};
        });
    ASSERT_EQ(parts.size(), 11u);
    for (std::size_t c = 0; c < parts.size(); ++c) {
      EXPECT_EQ(parts[c].first, 1000 * c);
      EXPECT_EQ(parts[c].second, std::min<std::size_t>(10'001, 1000 * (c + 1)));
    }
    EXPECT_TRUE(per_chunk<int>(0, 16, [](std::size_t, std::size_t) { return 1; }).empty());
  }
}

TEST(Schedule, GreedyMakespanOfHandMadeLoops) {
  EXPECT_DOUBLE_EQ(greedy_makespan(std::vector<double>(8, 1.0), 4), 2.0);
  EXPECT_DOUBLE_EQ(greedy_makespan(std::vector<double>(8, 1.0), 1), 8.0);
  EXPECT_DOUBLE_EQ(greedy_makespan(std::vector<double>(8, 1.0), 64), 1.0);
  EXPECT_DOUBLE_EQ(greedy_makespan({5, 1, 1, 1}, 2), 5.0);
  EXPECT_DOUBLE_EQ(greedy_makespan({1, 1, 1, 5}, 2), 6.0);  // the long one last
  EXPECT_DOUBLE_EQ(greedy_makespan({}, 4), 0.0);
}

TEST(Schedule, ProfileOfAStageWithASerialPartAndALoop) {
  // Stage "a": 10 s; a loop of 8 one-second chunks on 2 workers from 2 s
  // to 6 s; the rest (6 s) serial. Stage "b": 3 s, no loop (a serial chain).
  constexpr std::int64_t s = 1'000'000'000;
  TraceLog log{.stages = {"a", "b"}};
  log.events.push_back({.stage = 0, .worker = -1, .begin_ns = 0, .end_ns = 10 * s});
  for (int k = 0; k < 8; ++k)
    log.events.push_back({.stage = 0,
                          .worker = k % 2,
                          .begin_ns = (2 + k / 2) * s,
                          .end_ns = (3 + k / 2) * s,
                          .loop = 1});
  log.events.push_back({.stage = 1, .worker = -1, .begin_ns = 10 * s, .end_ns = 13 * s});
  // So do named steps inside "a"'s serial part, one in another.
  log.names = {"step", "outer"};
  log.events.push_back({.stage = 0, .worker = kSpanWorker, .begin_ns = 7 * s, .end_ns = 9 * s});
  log.events.push_back(
      {.stage = 0, .worker = kSpanWorker, .begin_ns = 13 * s / 2, .end_ns = 19 * s / 2, .name = 1});
  const std::vector<StageProfile> p = profile(log, {1, 2, 8});
  ASSERT_EQ(p.size(), 2u);
  EXPECT_EQ(p[0].stage, "a");
  EXPECT_DOUBLE_EQ(p[0].serial, 6.0);
  EXPECT_DOUBLE_EQ(p[0].work, 14.0);
  EXPECT_DOUBLE_EQ(p[0].span, 7.0);
  EXPECT_DOUBLE_EQ(p[0].predicted[0], 14.0);
  EXPECT_DOUBLE_EQ(p[0].predicted[1], 10.0);  // what was measured on 2
  EXPECT_DOUBLE_EQ(p[0].predicted[2], 7.0);
  // Its serial part by the innermost step: 2 s in "step" (7-9 s), 1 s in
  // "outer" around it (6.5-9.5 s), 3 s in none (0-2, 6-6.5, 9.5-10 s).
  ASSERT_EQ(p[0].serial_steps.size(), 3u);
  EXPECT_EQ(p[0].serial_steps[0].first, "");
  EXPECT_DOUBLE_EQ(p[0].serial_steps[0].second, 3.0);
  EXPECT_EQ(p[0].serial_steps[1].first, "step");
  EXPECT_DOUBLE_EQ(p[0].serial_steps[1].second, 2.0);
  EXPECT_EQ(p[0].serial_steps[2].first, "outer");
  EXPECT_DOUBLE_EQ(p[0].serial_steps[2].second, 1.0);
  EXPECT_DOUBLE_EQ(p[1].work, 3.0);
  EXPECT_DOUBLE_EQ(p[1].span, 3.0);
  for (double t : p[1].predicted) EXPECT_DOUBLE_EQ(t, 3.0);
  EXPECT_DOUBLE_EQ(p[1].parallelism(), 1.0);
}

TEST(Schedule, ALoopInsideAnothersChunkIsCountedOnce) {
  // One stage, 6 s: 1 s serial, then a loop of two 4 s chunks on 2
  // workers (1-5 s), one of which runs a loop of four 1 s chunks inside
  // it (2-4 s, on both workers), then 1 s serial. The inner loop's time
  // is in its outer chunk: work 2 + 8, span 2 + 4.
  constexpr std::int64_t s = 1'000'000'000;
  TraceLog log{.stages = {"a"}};
  log.events.push_back({.stage = 0, .worker = -1, .begin_ns = 0, .end_ns = 6 * s});
  for (int k = 0; k < 2; ++k)
    log.events.push_back({.stage = 0, .worker = k, .begin_ns = s, .end_ns = 5 * s, .loop = 1});
  for (int k = 0; k < 4; ++k)
    log.events.push_back({.stage = 0,
                          .worker = k % 2,
                          .begin_ns = (2 + k / 2) * s,
                          .end_ns = (3 + k / 2) * s,
                          .loop = 2});
  const std::vector<StageProfile> p = profile(log, {1, 2});
  ASSERT_EQ(p.size(), 1u);
  EXPECT_DOUBLE_EQ(p[0].serial, 2.0);
  EXPECT_DOUBLE_EQ(p[0].work, 10.0);
  EXPECT_DOUBLE_EQ(p[0].span, 6.0);
  EXPECT_DOUBLE_EQ(p[0].predicted[0], 10.0);
  EXPECT_DOUBLE_EQ(p[0].predicted[1], 6.0);
  ASSERT_EQ(p[0].serial_steps.size(), 1u);
  EXPECT_DOUBLE_EQ(p[0].serial_steps[0].second, 2.0);
}

// Terms of wildly different magnitude make the sum order-sensitive: any
// change of order with the thread count would show in the last bits.
double term(std::size_t i) {
  return std::sin(static_cast<double>(i)) * std::pow(10.0, static_cast<double>(i % 17));
}

TEST(Threading, OrderedSumIsBitwiseIndependentOfThreadCount) {
  const std::size_t n = 100000;
  double reference;
  {
    ThreadLimit one(1);
    EXPECT_EQ(active_threads(), 1);
    reference = ordered_sum(n, 64, term);
  }
  for (int threads : {2, 3, 8}) {
    for (int repeat = 0; repeat < 5; ++repeat) {
      ThreadLimit limit(threads);
      const double sum = ordered_sum(n, 64, term);
      EXPECT_EQ(std::memcmp(&sum, &reference, sizeof(double)), 0) << threads << " threads: " << sum;
    }
  }
  // And it is the sum: against a plain sequential loop, within rounding.
  double plain = 0;
  for (std::size_t i = 0; i < n; ++i) plain += term(i);
  EXPECT_NEAR(reference, plain, 1e-12 * std::fabs(plain) + 1e6);
}

// first_touch writes an element at most 4 KB after the last, from the
// first to within 4 KB of the end (so every page is written), and few
// more than one per page, the same on any thread count.
TEST(Threading, FirstTouchWritesAnElementOfEveryPage) {
  struct Item {
    std::uint32_t a = 7, b = 7, c = 7, d = 7, e = 7;
  };
  constexpr std::size_t kPerPage = 4096 / sizeof(Item);  // 204
  std::vector<std::size_t> first_written;
  for (int threads : {1, 2, 16}) {
    ThreadLimit limit(threads);
    const std::size_t n = 300'001;
    std::vector<Item> v(n, Item{1, 1, 1, 1, 1});
    first_touch(v.data(), n);
    std::vector<std::size_t> written;
    for (std::size_t k = 0; k < n; ++k)
      if (v[k].a == 7) written.push_back(k);
    ASSERT_FALSE(written.empty());
    EXPECT_EQ(written.front(), 0u);
    EXPECT_LE(n - 1 - written.back(), kPerPage);
    for (std::size_t k = 1; k < written.size(); ++k)
      ASSERT_LE(written[k] - written[k - 1], kPerPage) << "after element " << written[k - 1];
    EXPECT_LE(written.size(), n / kPerPage + n / (std::size_t{1} << 16) + 2);
    if (first_written.empty())
      first_written = written;
    else
      EXPECT_EQ(written, first_written) << threads << " threads";
  }
}

TEST(BlockPartition, CoversAllItemsInKeyOrder) {
  std::vector<std::uint64_t> keys = {5, 3, 9, 3, 1, 7, 2};
  BlockPartition p(keys, 3);
  ASSERT_EQ(p.block_count(), 3u);
  EXPECT_EQ(p.item_count(), keys.size());
  std::vector<std::uint32_t> expected = {4, 6, 1, 3, 0, 5, 2};
  EXPECT_EQ(p.order(), expected);
  EXPECT_EQ(p.block_end(2) - p.block_begin(2), 1);
}

TEST(BlockPartition, MortonCodeKeepsNeighboursClose) {
  EXPECT_EQ(morton_code(0, 0, 0), 0u);
  EXPECT_EQ(morton_code(1, 0, 0), 1u);
  EXPECT_EQ(morton_code(0, 1, 0), 2u);
  EXPECT_EQ(morton_code(0, 0, 1), 4u);
  EXPECT_LT(morton_code(1, 1, 1), morton_code(2, 0, 0));
}

TEST(HugePages, ABlocksShortTailIsOnSmallPages) {
  using huge_pages_detail::rounded;
  constexpr std::size_t kMB = std::size_t{1} << 20;
  EXPECT_EQ(rounded(100), 4096u);
  EXPECT_EQ(rounded(2 * kMB), 2 * kMB);
  EXPECT_EQ(rounded(2 * kMB + 1), 2 * kMB + 4096);  // a short tail: 4 KB pages
  EXPECT_EQ(rounded(2 * kMB + kMB / 2), 2 * kMB + kMB / 2);
  EXPECT_EQ(rounded(3 * kMB), 4 * kMB);  // half a huge page or more: one of its own
  EXPECT_EQ(rounded(5 * kMB + 3), 6 * kMB);
}

// The resident memory of this process, from /proc/self/statm (0 where absent).
std::size_t resident() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return 0;
  unsigned long long size = 0, pages = 0;
  const int read = std::fscanf(f, "%llu %llu", &size, &pages);
  std::fclose(f);
  return read == 2 ? static_cast<std::size_t>(pages) * 4096 : 0;
}

TEST(HugePages, AnArrayJustOverAHugePageHoldsLittleMoreThanItsBytes) {
  // 2 MB + 64 KB written whole: on a huge page for its tail it held 4 MB.
  constexpr std::size_t kBytes = (std::size_t{2} << 20) + (64 << 10);
#if defined(__SANITIZE_THREAD__)
  // (The TSan build's shadow of the written bytes is resident too: 11.6 MB.)
  GTEST_SKIP() << "resident memory under ThreadSanitizer includes its shadow";
#endif
  const std::size_t before = resident();
  HugeVector<char> v(kBytes);
  std::memset(v.data(), 1, v.size());
  const std::size_t after = resident();
  if (before == 0) GTEST_SKIP() << "no /proc/self/statm";
  EXPECT_LT(after - before, kBytes + (std::size_t{1} << 20)) << before << " -> " << after;
  EXPECT_EQ(std::count(v.begin(), v.end(), 1), static_cast<std::ptrdiff_t>(kBytes));
}

TEST(HugePages, VectorsKeepTheirValuesAcrossEveryKindOfBlock) {
  // Grown element by element across short and long tails and whole huge
  // pages, then shrunk and its room given back.
  HugeVector<std::uint64_t> v;
  for (std::uint64_t i = 0; i < (std::uint64_t{7} << 20) / 8; ++i) v.push_back(i * 3);
  for (std::uint64_t i = 0; i < v.size(); ++i) ASSERT_EQ(v[i], i * 3) << i;
  v.resize((std::size_t{2} << 20) / 8 + 100);
  release_back(v);
  for (std::uint64_t i = 0; i < v.size(); ++i) ASSERT_EQ(v[i], i * 3) << i;
}

}  // namespace
}  // namespace rad::parallel
