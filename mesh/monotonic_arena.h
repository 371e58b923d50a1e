// A bump allocator over one reserved address range, for CGAL's containers
// inside mesh/ only (never included by other libraries).
//
// Why: CGAL's 2D mesher keeps clusters in std::map<Vertex_handle, ...>, i.e.
// ordered by address. With the default allocator those addresses depend on
// the heap's history (what ran before, how many threads), so the same
// polygon could be meshed differently from run to run. Here addresses grow
// with allocation order, so the mesh depends on the input alone.
#pragma once

#include <sys/mman.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>

namespace rad::mesh::detail {

class MonotonicArena {
 public:
  // Reserves address space only; pages are committed as they are touched.
  explicit MonotonicArena(std::size_t reserve_bytes = std::size_t{1} << 36) : size_(reserve_bytes) {
    void* p = ::mmap(nullptr, size_, PROT_READ | PROT_WRITE,
                     MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
    if (p == MAP_FAILED) throw std::bad_alloc();
    base_ = static_cast<std::byte*>(p);
  }
  ~MonotonicArena() { ::munmap(base_, size_); }
  MonotonicArena(const MonotonicArena&) = delete;
  MonotonicArena& operator=(const MonotonicArena&) = delete;

  void* allocate(std::size_t bytes, std::size_t alignment) {
    std::size_t offset = (used_ + alignment - 1) / alignment * alignment;
    if (offset + bytes > size_) throw std::bad_alloc();
    used_ = offset + bytes;
    return base_ + offset;
  }
  // Forgets everything allocated (none of it may be used again) and keeps
  // the pages of the first `keep` bytes for the next use; those beyond go
  // back to the system.
  void reset(std::size_t keep = std::size_t{64} << 20) {
    if (used_ > keep) ::madvise(base_ + keep, used_ - keep, MADV_DONTNEED);
    used_ = 0;
  }
  // This thread's arena, reset and reused from one surface to the next: an
  // mmap and munmap per surface cost page-table work and, with several
  // threads, TLB shootdowns under the address-space lock (59% of office3's
  // meshing time was in the kernel). Its base is fixed for the thread, and
  // what the mesh depends on is the order of addresses within one use.
  static MonotonicArena& of_this_thread() {
    thread_local MonotonicArena arena;
    return arena;
  }
  bool owns(const void* p) const {
    auto* b = static_cast<const std::byte*>(p);
    return b >= base_ && b < base_ + size_;
  }

  // The arena that ArenaAllocator uses on this thread (null: the heap).
  static MonotonicArena*& current() {
    thread_local MonotonicArena* arena = nullptr;
    return arena;
  }

 private:
  std::byte* base_ = nullptr;
  std::size_t size_ = 0;
  std::size_t used_ = 0;
};

// Makes an arena current for a scope.
class ArenaScope {
 public:
  explicit ArenaScope(MonotonicArena& arena) : previous_(MonotonicArena::current()) {
    MonotonicArena::current() = &arena;
  }
  ~ArenaScope() { MonotonicArena::current() = previous_; }

 private:
  MonotonicArena* previous_;
};

template <class T>
struct ArenaAllocator {
  using value_type = T;
  ArenaAllocator() = default;
  template <class U>
  ArenaAllocator(const ArenaAllocator<U>&) {}
  template <class U>
  struct rebind {
    using other = ArenaAllocator<U>;
  };
  T* allocate(std::size_t n) {
    if (MonotonicArena* arena = MonotonicArena::current())
      return static_cast<T*>(arena->allocate(n * sizeof(T), alignof(T)));
    return std::allocator<T>().allocate(n);
  }
  void deallocate(T* p, std::size_t n) {
    MonotonicArena* arena = MonotonicArena::current();
    if (arena && arena->owns(p)) return;  // released with the arena
    std::allocator<T>().deallocate(p, n);
  }
  friend bool operator==(const ArenaAllocator&, const ArenaAllocator&) { return true; }
  friend bool operator!=(const ArenaAllocator&, const ArenaAllocator&) { return false; }
};

}  // namespace rad::mesh::detail
