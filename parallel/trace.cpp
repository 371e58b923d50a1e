#include "parallel/trace.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <deque>
#include <mutex>

namespace rad::parallel {

namespace {

// One buffer per worker index, written only by that worker while a loop
// runs; workers beyond them (none with TBB's indices below its
// concurrency) share one under the mutex.
constexpr int kWorkerBuffers = 1024;

struct Recorder {
  std::atomic<bool> on{false};
  std::atomic<std::uint32_t> stage{0};
  std::atomic<std::uint32_t> loops{0};
  std::mutex mutex;  // stages, overflow, start and stop
  std::vector<std::string> stages, names;
  std::int64_t stage_begin_ns = 0;
  std::int64_t origin_ns = 0;
  // Deques, not vectors: a vector's growth copied its events and faulted
  // in fresh pages between two chunks, time the profile then counted as
  // serial (a 5.8 ms gap inside the Cornell box's interpolants loop, on
  // one thread).
  std::vector<std::deque<TraceEvent>> buffers;
  std::deque<TraceEvent> overflow;  // the stages' spans too
};

Recorder& recorder() {
  static Recorder r;
  return r;
}

std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::uint32_t stage_index(Recorder& r, const std::string& stage) {
  const auto it = std::find(r.stages.begin(), r.stages.end(), stage);
  if (it != r.stages.end()) return static_cast<std::uint32_t>(it - r.stages.begin());
  r.stages.push_back(stage);
  return static_cast<std::uint32_t>(r.stages.size() - 1);
}

}  // namespace

namespace detail {

std::int64_t trace_clock_ns() {
  return steady_ns() - recorder().origin_ns;
}

std::uint32_t next_loop() {
  return tracing() ? ++recorder().loops : 0;
}

void record_chunk(std::uint32_t loop, int worker, std::int64_t begin_ns, std::int64_t end_ns) {
  Recorder& r = recorder();
  const TraceEvent e{r.stage.load(std::memory_order_relaxed), worker, begin_ns, end_ns, loop};
  if (worker >= 0 && worker < kWorkerBuffers) {
    r.buffers[static_cast<std::size_t>(worker)].push_back(e);
    return;
  }
  const std::lock_guard<std::mutex> lock(r.mutex);
  r.overflow.push_back(e);
}

}  // namespace detail

void start_trace() {
  Recorder& r = recorder();
  const std::lock_guard<std::mutex> lock(r.mutex);
  r.buffers.assign(kWorkerBuffers, {});
  r.overflow.clear();
  r.stages.assign(1, "start");
  r.names.clear();
  r.stage = 0;
  r.loops = 0;
  r.origin_ns = steady_ns();
  r.stage_begin_ns = 0;
  r.on = true;
}

bool tracing() {
  return recorder().on.load(std::memory_order_relaxed);
}

void trace_stage(const std::string& stage) {
  Recorder& r = recorder();
  if (!tracing()) return;
  const std::lock_guard<std::mutex> lock(r.mutex);
  const std::int64_t now = detail::trace_clock_ns();
  r.overflow.push_back({r.stage.load(), kStageWorker, r.stage_begin_ns, now});
  r.stage = stage_index(r, stage);
  r.stage_begin_ns = now;
}

TraceSpan::TraceSpan(const char* name) : name_(name) {
  if (tracing()) begin_ns_ = detail::trace_clock_ns();
}

TraceSpan::~TraceSpan() {
  if (begin_ns_ < 0 || !tracing()) return;
  Recorder& r = recorder();
  const std::int64_t end = detail::trace_clock_ns();
  const std::lock_guard<std::mutex> lock(r.mutex);
  const auto it = std::find(r.names.begin(), r.names.end(), name_);
  const auto name = static_cast<std::uint32_t>(it - r.names.begin());
  if (it == r.names.end()) r.names.emplace_back(name_);
  r.overflow.push_back({r.stage.load(), kSpanWorker, begin_ns_, end, 0, name});
}

TraceLog stop_trace() {
  Recorder& r = recorder();
  TraceLog log;
  if (!tracing()) return log;
  const std::lock_guard<std::mutex> lock(r.mutex);
  r.overflow.push_back({r.stage.load(), kStageWorker, r.stage_begin_ns, detail::trace_clock_ns()});
  r.on = false;
  log.stages = r.stages;
  log.names = r.names;
  for (std::deque<TraceEvent>& b : r.buffers)
    log.events.insert(log.events.end(), b.begin(), b.end());
  log.events.insert(log.events.end(), r.overflow.begin(), r.overflow.end());
  r.buffers.clear();
  r.overflow.clear();
  return log;
}

}  // namespace rad::parallel
