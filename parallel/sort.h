// A parallel sort whose result does not depend on the thread count.
#pragma once

#include <algorithm>
#include <cstddef>
#include <functional>
#include <utility>
#include <vector>

#include "parallel/threading.h"

namespace rad::parallel {

namespace sort_detail {
// How many of a's first elements are among the first k of the stable
// merge of a and b (a's before b's equal ones): the merge path's split
// (Odeh, Green, Mwassi, Shmueli & Birk 2012), by bisection.
template <class T, class Less>
std::size_t merge_split(const T* a, std::size_t na, const T* b, std::size_t nb, std::size_t k,
                        Less& less) {
  std::size_t lo = k > nb ? k - nb : 0, hi = std::min(k, na);
  while (lo < hi) {
    const std::size_t mid = lo + (hi - lo) / 2;
    // a[mid] is among the first k unless b[k - mid - 1] goes before it.
    if (less(b[k - mid - 1], a[mid]))
      hi = mid;
    else
      lo = mid + 1;
  }
  return lo;
}
}  // namespace sort_detail

// Sorts v by `less`: fixed blocks sorted in parallel, then merged in
// pairs, level by level, each level's output in pieces of one block
// merged in parallel (each piece's inputs found by the merge path, so the
// last levels are not one or two long chunks: the exposure's sort of the
// Cornell box's patches lost 0.8 ms of 2.2 at 16 workers that way, issue
// 17). The pieces depend on v's size alone, and a piece merges what one
// std::merge of the pair writes there. Where `less` orders every two
// elements that are not equal (a total order), the result is the one
// sorted sequence on any thread count. (The exposure's percentile sort
// and the surfaces' edge sorts were 8-15 ms each of office3.mgf's serial
// time on one thread, issue 17.)
template <class T, class Alloc, class Less = std::less<>>
void sort(std::vector<T, Alloc>& v, Less less = {}) {
  constexpr std::size_t kBlock = std::size_t{1} << 12;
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
    for_chunks(n, kBlock, [&](std::size_t begin, std::size_t end) {
      // The pair whose output holds [begin, end), and the piece's inputs.
      const std::size_t lo = begin / (2 * width) * (2 * width), mid = std::min(n, lo + width),
                        hi = std::min(n, lo + 2 * width);
      const T* a = from + lo;
      const T* b = from + mid;
      const std::size_t na = mid - lo, nb = hi - mid;
      const std::size_t ia = sort_detail::merge_split(a, na, b, nb, begin - lo, less),
                        ja = sort_detail::merge_split(a, na, b, nb, end - lo, less);
      std::merge(a + ia, a + ja, b + (begin - lo - ia), b + (end - lo - ja), to + begin, less);
    });
    std::swap(from, to);
  }
  if (from != v.data())
    for_chunks(n, kBlock, [&](std::size_t begin, std::size_t end) {
      std::copy(from + begin, from + end, v.data() + begin);
    });
}

}  // namespace rad::parallel
