// Peak resident memory per stage of a run, for the report. Linux keeps one
// high-water mark per process (VmHWM in /proc/self/status); each stage
// boundary reads it into the stage that ends and resets it (writing 5 to
// /proc/self/clear_refs), so that the next stage's peak starts from the
// memory then in use. Where the reset is refused the peaks are cumulative
// (said by resettable()). A stage entered again keeps its largest peak.
#pragma once

#include <cstddef>
#include <map>
#include <mutex>
#include <string>

namespace rad {

class StageMemory {
 public:
  // The process's one record (the high-water mark is per process).
  static StageMemory& process();

  // Ends the current stage, if any, and starts `stage`.
  void enter(const std::string& stage);
  // Ends the current stage and returns every stage's peak in bytes; the
  // record starts again empty.
  std::map<std::string, std::size_t> finish();
  bool resettable() const { return resettable_; }

 private:
  void close_current();

  std::mutex mutex_;
  std::string current_;
  std::map<std::string, std::size_t> peaks_;
  bool resettable_ = true;
};

// Current resident memory and its high-water mark, in bytes (0 where
// /proc/self/status cannot be read).
std::size_t resident_bytes();
std::size_t peak_resident_bytes();

}  // namespace rad
