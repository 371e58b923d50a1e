// A parallel sort whose result does not depend on the thread count.
#pragma once

#include <algorithm>
#include <cstddef>
#include <functional>
#include <utility>
#include <vector>

#include "parallel/threading.h"

namespace rad::parallel {

// Sorts v by `less`: fixed blocks sorted in parallel, then merged in
// pairs, each level's merges in parallel (the blocks depend on v's size
// alone). Where `less` orders every two elements that are not equal (a
// total order), the result is the one sorted sequence on any thread
// count. (The exposure's percentile sort and the surfaces' edge sorts
// were 8-15 ms each of office3.mgf's serial time on one thread, issue 17.)
template <class T, class Alloc, class Less = std::less<>>
void sort(std::vector<T, Alloc>& v, Less less = {}) {
  constexpr std::size_t kBlock = std::size_t{1} << 14;
  const std::size_t n = v.size();
  if (n <= 2 * kBlock) {
    std::sort(v.begin(), v.end(), less);
    return;
  }
  for_chunks(n, kBlock, [&](std::size_t begin, std::size_t end) {
    std::sort(v.begin() + static_cast<std::ptrdiff_t>(begin),
              v.begin() + static_cast<std::ptrdiff_t>(end), less);
  });
  std::vector<T, Alloc> other(n);
  T* from = v.data();
  T* to = other.data();
  for (std::size_t width = kBlock; width < n; width *= 2) {
    const std::size_t pairs = (n + 2 * width - 1) / (2 * width);
    for_each_index(pairs, 1, [&](std::size_t k) {
      const std::size_t lo = 2 * k * width, mid = std::min(n, lo + width),
                        hi = std::min(n, lo + 2 * width);
      std::merge(from + lo, from + mid, from + mid, from + hi, to + lo, less);
    });
    std::swap(from, to);
  }
  if (from != v.data())
    for_chunks(n, kBlock, [&](std::size_t begin, std::size_t end) {
      std::copy(from + begin, from + end, v.data() + begin);
    });
}

}  // namespace rad::parallel
