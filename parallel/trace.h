// A task trace of the parallel loops, when asked for: each chunk's start,
// end and worker, under the stage the engine is in (issue 17). Off by
// default; off, a loop pays one relaxed atomic load per chunk.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace rad::parallel {

struct TraceEvent {
  std::uint32_t stage = 0;  // index into TraceLog::stages
  std::int32_t worker = 0;  // -1: the stage itself, on the thread that runs the stages
  std::int64_t begin_ns = 0, end_ns = 0;  // since start_trace()
  std::uint32_t loop = 0;                 // which for_chunks call (numbered from 1); 0: a stage
};

struct TraceLog {
  std::vector<std::string> stages;
  std::vector<TraceEvent> events;  // by worker, then in the order recorded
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
