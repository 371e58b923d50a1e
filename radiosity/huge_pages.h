// An allocator for the hierarchical solver's large arrays (links, elements,
// member samples): blocks of 2 MB and more are aligned to 2 MB and marked
// for transparent huge pages (madvise MADV_HUGEPAGE; Debian's default THP
// mode is "madvise"). Each 4 KB page of a fresh block otherwise costs a page
// fault on first touch, and refinement allocates its arrays anew each
// round: measured 2.72 s -> 1.4 s for the Cornell box at epsilon 3e-6 and
// 15.3 s -> 6.9 s for corridor.mgf at the defaults (docs/performance.md).
#pragma once

#include <sys/mman.h>

#include <cstddef>
#include <cstdlib>
#include <new>
#include <vector>

namespace rad {

inline constexpr std::size_t kHugePageBytes = std::size_t{2} << 20;

template <class T>
struct HugePageAllocator {
  using value_type = T;
  HugePageAllocator() = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U>&) {}

  T* allocate(std::size_t n) {
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kHugePageBytes) return static_cast<T*>(::operator new(bytes));
    const std::size_t rounded = (bytes + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes;
    void* p = std::aligned_alloc(kHugePageBytes, rounded);
    if (p == nullptr) throw std::bad_alloc();
    madvise(p, rounded, MADV_HUGEPAGE);  // advice only: no huge pages is no error
    return static_cast<T*>(p);
  }
  void deallocate(T* p, std::size_t n) {
    if (n * sizeof(T) < kHugePageBytes)
      ::operator delete(p);
    else
      std::free(p);
  }
  template <class U>
  bool operator==(const HugePageAllocator<U>&) const {
    return true;
  }
};

template <class T>
using HugeVector = std::vector<T, HugePageAllocator<T>>;

}  // namespace rad
