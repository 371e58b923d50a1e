// The ThreadSanitizer backend of parallel/threading.h: plain std::thread
// teams. Debian's libtbb is not built with -fsanitize=thread, so TSan cannot
// see TBB's task hand-offs and reports every TBB loop as a race; thread
// creation, join and std::atomic are all visible to it. Same chunks, same
// order of reductions, so results equal the TBB build's bit for bit.
#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>

#include "parallel/threading.h"
#include "parallel/trace.h"

namespace rad::parallel {

namespace {
std::atomic<int> thread_limit{0};  // 0: no ThreadLimit alive
}  // namespace

int hardware_threads() {
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

struct ThreadLimit::Impl {
  int previous = 0;
};

ThreadLimit::ThreadLimit(int threads) : impl_(std::make_unique<Impl>()), threads_(threads) {
  impl_->previous = thread_limit.load();
  if (threads > 0) {
    // Like tbb::global_control: the most restrictive live limit wins.
    thread_limit = impl_->previous > 0 ? std::min(impl_->previous, threads) : threads;
  } else {
    threads_ = hardware_threads();
  }
}

ThreadLimit::~ThreadLimit() {
  thread_limit = impl_->previous;
}

int active_threads() {
  const int limit = thread_limit.load();
  return limit > 0 ? limit : hardware_threads();
}

void for_chunks(std::size_t n, std::size_t grain,
                const std::function<void(std::size_t, std::size_t)>& body) {
  if (n == 0) return;
  grain = std::max<std::size_t>(grain, 1);
  const std::size_t chunks = (n + grain - 1) / grain;
  const std::size_t workers = std::min<std::size_t>(active_threads(), chunks);
  const std::uint32_t loop = detail::next_loop();
  std::atomic<std::size_t> next{0};
  std::exception_ptr failure;
  std::mutex failure_mutex;
  auto work = [&] {
    // Threads are made per loop (and loops may nest): a number of its own
    // per thread for the trace.
    static std::atomic<int> threads_seen{0};
    thread_local const int worker = threads_seen++;
    for (std::size_t c; (c = next.fetch_add(1)) < chunks;) {
      try {
        const bool traced = tracing();
        const std::int64_t begin = traced ? detail::trace_clock_ns() : 0;
        body(c * grain, std::min(n, (c + 1) * grain));
        if (traced) detail::record_chunk(loop, worker, begin, detail::trace_clock_ns());
      } catch (...) {
        const std::lock_guard<std::mutex> lock(failure_mutex);
        if (!failure) failure = std::current_exception();
        next = chunks;
      }
    }
  };
  std::vector<std::thread> team;
  for (std::size_t w = 1; w < workers; ++w) team.emplace_back(work);
  work();
  for (std::thread& t : team) t.join();
  if (failure) std::rethrow_exception(failure);
}

}  // namespace rad::parallel
