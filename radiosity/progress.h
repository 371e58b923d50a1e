// Progress reporting from the library to whoever prints (only apps/ does).
#pragma once

#include <atomic>
#include <cstddef>
#include <functional>
#include <mutex>
#include <string_view>

namespace rad {

// Called with a stage name and a fraction in [0, 1]. The library serialises
// calls, so an implementation need not be thread-safe.
using ProgressFn = std::function<void(std::string_view stage, double fraction)>;

// Counts finished work items from any thread and forwards the fraction to a
// ProgressFn at most every 1/256 of the work, under a lock.
class ProgressCounter {
 public:
  ProgressCounter(const ProgressFn& fn, std::string_view stage, std::size_t total)
      : fn_(fn), stage_(stage), total_(total ? total : 1) {
    if (fn_) fn_(stage_, 0.0);
  }
  void add(std::size_t done) {
    if (!fn_) return;
    const std::size_t now = done_.fetch_add(done) + done;
    const std::size_t step = total_ / 256 + 1;
    if (now / step != (now - done) / step || now >= total_) {
      std::lock_guard lock(mutex_);
      fn_(stage_, std::min(1.0, static_cast<double>(now) / static_cast<double>(total_)));
    }
  }
  void finish() {
    if (fn_) fn_(stage_, 1.0);
  }

 private:
  const ProgressFn& fn_;
  std::string_view stage_;
  std::size_t total_;
  std::atomic<std::size_t> done_{0};
  std::mutex mutex_;
};

}  // namespace rad
