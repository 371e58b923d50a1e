// Thread ownership for the whole engine: one place decides how many worker
// threads exist, and every parallel loop goes through the deterministic
// helpers below so that no result depends on the thread count.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <vector>

namespace rad::parallel {

// Number of hardware threads used without a limit.
int hardware_threads();

// Limits the engine to `threads` workers for the lifetime of the object
// (tbb::global_control; the sanitizer backend keeps its own limit).
// threads <= 0 keeps the hardware default.
class ThreadLimit {
 public:
  explicit ThreadLimit(int threads);
  ~ThreadLimit();
  ThreadLimit(const ThreadLimit&) = delete;
  ThreadLimit& operator=(const ThreadLimit&) = delete;
  int threads() const { return threads_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int threads_;
};

// Threads currently allowed (respecting an active ThreadLimit).
int active_threads();

// Calls body(begin, end) over [0, n) split into fixed chunks of `grain`
// indices. The chunk boundaries depend on n and grain only, never on the
// thread count, so a body that writes per-index (or per-chunk) outputs gives
// identical results with any number of threads.
void for_chunks(std::size_t n, std::size_t grain,
                const std::function<void(std::size_t begin, std::size_t end)>& body);

// Calls body(i) for every i in [0, n); same partition guarantees as for_chunks.
void for_each_index(std::size_t n, std::size_t grain, const std::function<void(std::size_t)>& body);

// part(begin, end) of each fixed chunk of `grain` indices, in parallel,
// returned in chunk order: combined in that order, a result that does not
// depend on the thread count (sums, lists in index order).
template <class T, class Part>
std::vector<T> per_chunk(std::size_t n, std::size_t grain, Part part) {
  grain = grain > 0 ? grain : 1;
  std::vector<T> out((n + grain - 1) / grain);
  for_chunks(n, grain,
             [&](std::size_t begin, std::size_t end) { out[begin / grain] = part(begin, end); });
  return out;
}

// The pages of a new array of n T at `data` first touched in parallel,
// each chunk its own run of them (an element written at most 4 KB after
// the last, so that every page is written): for an array that is then
// filled in scattered order, or in many small chunks, where the chunk that
// first writes into each (huge) page would fault it in and zero it alone
// (a counting sort's first piece faulted nearly every page of its output:
// one chunk of 22 ms in a loop of 27, office3.mgf, issue 17). What it
// writes is garbage to be overwritten.
// Chunks of 64 KB: 64 k elements, 1.3 MB of links, made two chunks of the
// Cornell box's first groupings, 3.1 and 1.7 ms of faults (issue 17).
template <class T>
void first_touch(T* data, std::size_t n) {
  constexpr std::size_t kStep = sizeof(T) < 4096 ? 4096 / sizeof(T) : 1;
  for_chunks(n, 16 * kStep, [&](std::size_t begin, std::size_t end) {
    for (std::size_t k = begin; k < end; k += kStep) data[k] = T{};
  });
}

// Sum of term(i) over [0, n), deterministic: partial sums over fixed chunks,
// then added in chunk order. Bitwise identical for any thread count.
double ordered_sum(std::size_t n, std::size_t grain,
                   const std::function<double(std::size_t)>& term);

// Where each fixed chunk of `grain` indices starts its output in a pack in
// index order: count(begin, end) per chunk in parallel, then their prefix
// sums in chunk order (chunk c writes from offsets[c]; offsets.back() is
// the total). A second for_chunks with the same grain fills the output.
std::vector<std::size_t> chunk_offsets(
    std::size_t n, std::size_t grain,
    const std::function<std::size_t(std::size_t begin, std::size_t end)>& count);
// The same where the output takes index i when flags[i] is nonzero (ones).
std::vector<std::size_t> flag_offsets(std::span<const std::uint8_t> flags, std::size_t grain);
// The indices whose flags are nonzero, in order (flag_offsets, then the
// chunks filled in parallel).
std::vector<std::uint32_t> flagged_indices(std::span<const std::uint8_t> flags, std::size_t grain);

}  // namespace rad::parallel
