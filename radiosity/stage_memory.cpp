#include "radiosity/stage_memory.h"

#include <algorithm>
#include <cstdio>
#include <cstring>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include "parallel/trace.h"

namespace rad {

namespace {

// A "Vm...:   1234 kB" line of /proc/self/status, in bytes.
std::size_t status_bytes(const char* key) {
  std::FILE* f = std::fopen("/proc/self/status", "r");
  if (!f) return 0;
  char line[256];
  std::size_t bytes = 0;
  const std::size_t length = std::strlen(key);
  while (std::fgets(line, sizeof line, f)) {
    if (std::strncmp(line, key, length) != 0) continue;
    unsigned long long kib = 0;
    if (std::sscanf(line + length, " %llu", &kib) == 1)
      bytes = static_cast<std::size_t>(kib) * 1024;
    break;
  }
  std::fclose(f);
  return bytes;
}

// Resets the high-water mark to the memory in use (Linux 4.0 and later).
bool reset_peak() {
  std::FILE* f = std::fopen("/proc/self/clear_refs", "w");
  if (!f) return false;
  const bool ok = std::fputs("5", f) >= 0;
  return std::fclose(f) == 0 && ok;
}

// Freed memory back to the system: glibc keeps the freed pages of its heap
// resident (office3.mgf: CGAL's triangulations left 245 MB resident when
// the links began, 136 MB after this), so without it one stage's garbage
// is counted in the next stage's peak.
void release_free_memory() {
#if defined(__GLIBC__)
  malloc_trim(0);
#endif
}

}  // namespace

std::size_t resident_bytes() {
  return status_bytes("VmRSS:");
}
std::size_t peak_resident_bytes() {
  return status_bytes("VmHWM:");
}

StageMemory& StageMemory::process() {
  static StageMemory record;
  return record;
}

void StageMemory::close_current() {
  if (current_.empty()) return;
  std::size_t& peak = peaks_[current_];
  peak = std::max(peak, peak_resident_bytes());
  // After the mesher only: its triangulations are the one large garbage
  // before the links; trimmed after every stage, the refinement's passes
  // faulted their scratch in again (the Cornell box: +25 ms serial).
  if (current_ == "mesh") release_free_memory();
  resettable_ = reset_peak() && resettable_;
}

void StageMemory::enter(const std::string& stage) {
  const std::lock_guard lock(mutex_);
  {
    // Reading /proc and resetting the high-water mark walk the process's
    // pages: about 1 ms on the Cornell box.
    const parallel::TraceSpan step("stage memory: peak read, reset");
    close_current();
  }
  current_ = stage;
  parallel::trace_stage(stage);
}

std::map<std::string, std::size_t> StageMemory::finish() {
  const std::lock_guard lock(mutex_);
  close_current();
  current_.clear();
  std::map<std::string, std::size_t> out;
  out.swap(peaks_);
  return out;
}

}  // namespace rad
