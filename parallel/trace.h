// A task trace of the parallel loops, when asked for: each chunk's start,
// end and worker, under the stage the engine is in (issue 17). Off by
// default; off, a loop pays one relaxed atomic load per chunk.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace rad::parallel {

// TraceEvent::worker of the spans that are not a loop's chunks.
constexpr std::int32_t kStageWorker = -1;  // the stage itself
constexpr std::int32_t kSpanWorker = -2;   // a TraceSpan inside it

struct TraceEvent {
  std::uint32_t stage = 0;  // index into TraceLog::stages
  // A worker's index (a chunk), or kStageWorker / kSpanWorker: both on
  // the thread that runs the stages.
  std::int32_t worker = 0;
  std::int64_t begin_ns = 0, end_ns = 0;  // since start_trace()
  std::uint32_t loop = 0;  // which for_chunks call (numbered from 1); 0: a stage or step
  std::uint32_t name = 0;  // a step's (TraceSpan): index into TraceLog::names
};

struct TraceLog {
  std::vector<std::string> stages;
  std::vector<std::string> names;  // of the steps (TraceSpan)
  std::vector<TraceEvent> events;  // by worker, then in the order recorded
};

// A named step of the current stage on the thread that runs the stages,
// around serial work and the loops it starts, so that the trace says what
// each gap between loops is (issue 17: no unaccounted gap over 1 ms):
// recorded when it ends, while tracing; otherwise one relaxed atomic load.
// Steps may nest. Not for a parallel loop's body.
class TraceSpan {
 public:
  explicit TraceSpan(const char* name);
  ~TraceSpan();
  TraceSpan(const TraceSpan&) = delete;
  TraceSpan& operator=(const TraceSpan&) = delete;

 private:
  const char* name_;
  std::int64_t begin_ns_ = -1;  // -1: not tracing when it began
};

// Starts recording (dropping what an earlier trace recorded).
void start_trace();
bool tracing();
// The engine enters `stage` (from the thread that runs the stages): ends
// the current stage's span and starts this one's. Nothing while not tracing.
void trace_stage(const std::string& stage);
// Stops, closes the current stage's span and hands over what was recorded.
TraceLog stop_trace();

namespace detail {
std::int64_t trace_clock_ns();
// Called by the backends: a number for each loop while tracing (0 when
// not), and around each of its chunks.
std::uint32_t next_loop();
void record_chunk(std::uint32_t loop, int worker, std::int64_t begin_ns, std::int64_t end_ns);
}  // namespace detail

}  // namespace rad::parallel
