// The production backend of parallel/threading.h: TBB.
#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/info.h>
#include <tbb/parallel_for.h>
#include <tbb/partitioner.h>
#include <tbb/task_arena.h>

#include <algorithm>

#include "parallel/threading.h"
#include "parallel/trace.h"

namespace rad::parallel {

int hardware_threads() {
  return tbb::info::default_concurrency();
}

struct ThreadLimit::Impl {
  std::unique_ptr<tbb::global_control> control;
};

ThreadLimit::ThreadLimit(int threads) : impl_(std::make_unique<Impl>()), threads_(threads) {
  if (threads > 0) {
    impl_->control = std::make_unique<tbb::global_control>(
        tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
  } else {
    threads_ = hardware_threads();
  }
}

ThreadLimit::~ThreadLimit() = default;

int active_threads() {
  return static_cast<int>(
      tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
}

void for_chunks(std::size_t n, std::size_t grain,
                const std::function<void(std::size_t, std::size_t)>& body) {
  if (n == 0) return;
  grain = std::max<std::size_t>(grain, 1);
  const std::size_t chunks = (n + grain - 1) / grain;
  const std::uint32_t loop = detail::next_loop();
  auto run = [&](std::size_t c) {
    if (!tracing()) {
      body(c * grain, std::min(n, (c + 1) * grain));
      return;
    }
    const std::int64_t begin = detail::trace_clock_ns();
    body(c * grain, std::min(n, (c + 1) * grain));
    detail::record_chunk(loop, tbb::this_task_arena::current_thread_index(), begin,
                         detail::trace_clock_ns());
  };
  // One chunk on this thread, without a TBB task: the sweeps' loops over
  // one height of the cluster tree are mostly this small, and each had
  // cost a task's start and end.
  if (chunks == 1) return run(0);
  // simple_partitioner with grain 1 over chunk indices: TBB never merges or
  // splits our chunks, so their boundaries are fixed by (n, grain) alone.
  tbb::parallel_for(
      tbb::blocked_range<std::size_t>(0, chunks, 1),
      [&](const tbb::blocked_range<std::size_t>& range) {
        for (std::size_t c = range.begin(); c != range.end(); ++c) run(c);
      },
      tbb::simple_partitioner());
}

}  // namespace rad::parallel
