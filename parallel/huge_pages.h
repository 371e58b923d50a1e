// An allocator for the hierarchical solver's large arrays (links, elements,
// member samples): blocks of 2 MB and more are aligned to 2 MB and marked
// for transparent huge pages (madvise MADV_HUGEPAGE; Debian's default THP
// mode is "madvise"). Each 4 KB page of a fresh block otherwise costs a page
// fault on first touch, and refinement allocates its arrays anew each
// round: measured 2.72 s -> 1.4 s for the Cornell box at epsilon 3e-6 and
// 15.3 s -> 6.9 s for corridor.mgf at the defaults (docs/performance.md).
#pragma once

#include <sys/mman.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

namespace rad {

inline constexpr std::size_t kHugePageBytes = std::size_t{2} << 20;

// A type whose large arrays are always assigned element by element before
// they are read (and may hold indeterminate values until then): a
// HugeVector of it made or grown with a size leaves the new elements
// unwritten, so their pages are first touched where they are assigned, in
// parallel loops, not zeroed by one thread (each pass's 13 M grouped links
// on office3.mgf: 0.10-0.14 s). It must be trivially copyable and
// destructible (its objects then begin their life in the storage).
template <class T>
inline constexpr bool kAssignedBeforeRead = false;

namespace huge_pages_detail {
// A block's last part, past its whole huge pages, is a huge page of its own
// only where it fills at least half of one: a huge page is resident whole
// from its first touch, so a short tail on one holds up to 2 MB for
// nothing (each of office2.mgf's arrays of a few MB), and on 4 KB pages a
// long tail costs a fault per page (about 3 us each on these machines:
// office2.mgf's default solve with every tail on 4 KB pages took 25,000
// more faults, 0.1 s of 10.7 s). With the rule the default solve's peak
// fell 296 -> 287-289 MB on office2.mgf and 452 -> 444 MB on office3.mgf, in
// the same time (docs/performance.md).
inline constexpr std::size_t kPageBytes = 4096;
inline bool huge_tail(std::size_t bytes) {
  return bytes % kHugePageBytes >= kHugePageBytes / 2;
}
inline std::size_t rounded(std::size_t bytes) {
  const std::size_t page = huge_tail(bytes) ? kHugePageBytes : kPageBytes;
  return (bytes + page - 1) / page * page;
}
// Mapped apart, not taken from the C library's heap: glibc raises its mmap
// threshold to the size of each mapped block it frees (up to 32 MB), after
// which aligned_alloc of a few MB came from the heap, and freeing it gave
// nothing back (the final gather's 16 MB of inner-point factors stayed
// resident through the output).
inline void* map_huge(std::size_t bytes) {
  const std::size_t span = bytes + kHugePageBytes;
  void* got = mmap(nullptr, span, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (got == MAP_FAILED) throw std::bad_alloc();
  char* const base = static_cast<char*>(got);
  const std::size_t head =
      (kHugePageBytes - reinterpret_cast<std::uintptr_t>(base) % kHugePageBytes) % kHugePageBytes;
  if (head > 0) munmap(base, head);
  if (span - head > bytes) munmap(base + head + bytes, span - head - bytes);
  // bytes is rounded(): 2 MB pages throughout, or a tail of 4 KB pages.
  const std::size_t advised = bytes / kHugePageBytes * kHugePageBytes;
  if (advised > 0) madvise(base + head, advised, MADV_HUGEPAGE);  // advice only: none is no error
  return base + head;
}
}  // namespace huge_pages_detail

// kOverwritten: every array of it is assigned element by element before it
// is read, whatever its type (OverwrittenVector).
template <class T, bool kOverwritten = false>
struct HugePageAllocator {
  using value_type = T;
  template <class U>
  struct rebind {
    using other = HugePageAllocator<U, kOverwritten>;
  };
  HugePageAllocator() = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U, kOverwritten>&) {}

  T* allocate(std::size_t n) {
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kHugePageBytes) return static_cast<T*>(::operator new(bytes));
    return static_cast<T*>(huge_pages_detail::map_huge(huge_pages_detail::rounded(bytes)));
  }
  void deallocate(T* p, std::size_t n) {
    if (n * sizeof(T) < kHugePageBytes)
      ::operator delete(p);
    else
      munmap(p, huge_pages_detail::rounded(n * sizeof(T)));
  }
  // Value-initialisation (a size given to the vector) of such a type
  // writes nothing.
  template <class U>
  void construct(U* p) {
    if constexpr (kOverwritten || kAssignedBeforeRead<U>) {
      static_assert(std::is_trivially_copyable_v<U> && std::is_trivially_destructible_v<U>);
    } else {
      ::new (static_cast<void*>(p)) U();
    }
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
  template <class U>
  bool operator==(const HugePageAllocator<U, kOverwritten>&) const {
    return true;
  }
};

template <class T>
using HugeVector = std::vector<T, HugePageAllocator<T>>;

// A HugeVector whose growth by a size (resize, the size constructor)
// writes nothing, for an array whose owner assigns every element before
// it is read, in parallel loops where its pages are then first touched
// (the output's patch and point arrays: zeroed by one thread, and each
// page faulted there, they were 0.2 s of office3.mgf's serial time, issue
// 17). T must be trivially copyable and destructible.
template <class T>
using OverwrittenVector = std::vector<T, HugePageAllocator<T, true>>;
// v sized n for an owner that assigns every element before reading it:
// where it must grow, the old contents are not copied (resize would copy
// them on one thread, first touching the new block's pages there: the
// sweeps' per-element arrays each pass that added elements).
template <class T>
void resize_overwritten(OverwrittenVector<T>& v, std::size_t n) {
  if (n > v.capacity()) v.clear();
  v.resize(n);
}

// Gives the pages of v's first `count` elements back to the system while
// v is still being read past them (a merge that is done with its inputs'
// fronts): those elements are then zero or garbage, and v is only to be
// freed. Only arrays the allocator mapped apart (2 MB and more, page
// aligned) are touched; smaller ones share the C library's heap.
template <class T>
void release_front(HugeVector<T>& v, std::size_t count) {
  if (v.capacity() * sizeof(T) < kHugePageBytes) return;
  constexpr std::size_t kPage = huge_pages_detail::kPageBytes;
  const std::size_t bytes = std::min(count, v.size()) * sizeof(T) / kPage * kPage;
  if (bytes > 0) madvise(static_cast<void*>(v.data()), bytes, MADV_DONTNEED);
}

// Gives back the pages of v's room past its size (an array shrunk in
// place that is not to grow again).
template <class T>
void release_back(HugeVector<T>& v) {
  if (v.capacity() * sizeof(T) < kHugePageBytes) return;
  constexpr std::size_t kPage = huge_pages_detail::kPageBytes;
  const std::size_t from = (v.size() * sizeof(T) + kPage - 1) / kPage * kPage;
  const std::size_t to = v.capacity() * sizeof(T) / kPage * kPage;
  if (to > from) madvise(reinterpret_cast<char*>(v.data()) + from, to - from, MADV_DONTNEED);
}

// An array that grows by blocks of at least 64 MB on huge pages and never
// moves what it holds: growing copies nothing and leaves no doubling room
// (the hierarchy's member samples grew to hundreds of MB by doubling, each
// growth a serial copy of them all: office3.mgf 0.3 s at once). Growing
// leaves the new elements for the caller to assign (in parallel, where
// their pages are first touched: value-initialising 160 MB of new samples
// at once took 0.25 s), so a block's pages past the size are never
// touched; and blocks that large are mapped and unmapped by the C library
// on their own (smaller ones came from its heap after the first was
// freed, and stayed: office3's peak +35%).
template <class T>
class BlockVector {
  // Objects of such a type begin their life in the allocated storage.
  static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>);

 public:
  static constexpr std::size_t kShift = [] {
    std::size_t shift = 0;
    while ((std::size_t{1} << shift) * sizeof(T) < (std::size_t{64} << 20)) ++shift;
    return shift;
  }();
  static constexpr std::size_t kBlock = std::size_t{1} << kShift;

  BlockVector() = default;
  BlockVector(const BlockVector&) = delete;
  BlockVector& operator=(const BlockVector&) = delete;
  ~BlockVector() {
    for (T* block : blocks_) HugePageAllocator<T>().deallocate(block, kBlock);
  }
  std::size_t size() const { return size_; }
  std::size_t capacity() const { return blocks_.size() * kBlock; }
  T& operator[](std::size_t i) { return blocks_[i >> kShift][i & (kBlock - 1)]; }
  const T& operator[](std::size_t i) const { return blocks_[i >> kShift][i & (kBlock - 1)]; }
  // Elements [size(), n) to be assigned before they are read.
  void grow_uninitialized(std::size_t n) {
    while (capacity() < n) blocks_.push_back(HugePageAllocator<T>().allocate(kBlock));
    size_ = std::max(size_, n);
  }
  void swap(BlockVector& other) noexcept {
    blocks_.swap(other.blocks_);
    std::swap(size_, other.size_);
  }

 private:
  std::vector<T*> blocks_;
  std::size_t size_ = 0;
};

}  // namespace rad
