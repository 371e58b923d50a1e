#include "parallel/schedule.h"

#include <algorithm>
#include <cstdint>
#include <functional>
#include <map>
#include <queue>

namespace rad::parallel {

double greedy_makespan(const std::vector<double>& durations, int workers) {
  workers = std::max(1, workers);
  // Min-heap of (time the worker is free, worker).
  using Slot = std::pair<double, int>;
  std::priority_queue<Slot, std::vector<Slot>, std::greater<>> free_at;
  for (int w = 0; w < workers; ++w) free_at.push({0.0, w});
  double makespan = 0;
  for (double d : durations) {
    const auto [t, w] = free_at.top();
    free_at.pop();
    free_at.push({t + d, w});
    makespan = std::max(makespan, t + d);
  }
  return makespan;
}

namespace {

using Interval = std::pair<std::int64_t, std::int64_t>;

// [begin, end) less the loops' spans, each stretch cut at the steps' ends
// and given to the innermost step around it (the one that began last).
std::vector<std::pair<std::string, double>> serial_steps(
    Interval stage, std::vector<Interval> loops, const std::vector<const TraceEvent*>& steps,
    const TraceLog& log) {
  std::ranges::sort(loops);
  std::vector<Interval> stretches;
  std::int64_t at = stage.first;
  for (const Interval& l : loops) {
    if (l.first > at) stretches.push_back({at, std::min(l.first, stage.second)});
    at = std::max(at, l.second);
  }
  if (stage.second > at) stretches.push_back({at, stage.second});
  std::vector<std::int64_t> cuts;
  for (const TraceEvent* s : steps) cuts.push_back(s->begin_ns), cuts.push_back(s->end_ns);
  std::ranges::sort(cuts);
  std::map<std::string, double> seconds;
  for (auto [from, to] : stretches) {
    auto cut = std::ranges::upper_bound(cuts, from);
    while (from < to) {
      const std::int64_t until = cut != cuts.end() && *cut < to ? *cut++ : to;
      const TraceEvent* inner = nullptr;
      for (const TraceEvent* s : steps)
        if (s->begin_ns <= from && s->end_ns >= until && (!inner || s->begin_ns >= inner->begin_ns))
          inner = s;
      seconds[inner ? log.names[inner->name] : ""] += static_cast<double>(until - from) * 1e-9;
      from = until;
    }
  }
  std::vector<std::pair<std::string, double>> out(seconds.begin(), seconds.end());
  std::ranges::stable_sort(out, [](const auto& a, const auto& b) { return a.second > b.second; });
  return out;
}

}  // namespace

std::vector<StageProfile> profile(const TraceLog& log, const std::vector<int>& workers) {
  struct Loop {
    std::int64_t begin = INT64_MAX, end = INT64_MIN;
    std::vector<std::pair<std::int64_t, double>> chunks;  // start, seconds
  };
  std::vector<std::uint32_t> order;  // the stages that appear
  std::map<std::uint32_t, double> wall;
  std::map<std::uint32_t, std::vector<Interval>> spans;           // a stage's own, each entry
  std::map<std::uint32_t, std::vector<const TraceEvent*>> steps;  // named steps in it
  std::map<std::uint32_t, std::map<std::uint32_t, Loop>> loops;   // stage: loop id: chunks
  for (const TraceEvent& e : log.events) {
    if (std::ranges::find(order, e.stage) == order.end()) order.push_back(e.stage);
    if (e.worker == kSpanWorker) {  // a named step: inside the stage's time
      steps[e.stage].push_back(&e);
      continue;
    }
    if (e.worker == kStageWorker) {
      wall[e.stage] += static_cast<double>(e.end_ns - e.begin_ns) * 1e-9;
      spans[e.stage].push_back({e.begin_ns, e.end_ns});
      continue;
    }
    Loop& l = loops[e.stage][e.loop];
    l.begin = std::min(l.begin, e.begin_ns);
    l.end = std::max(l.end, e.end_ns);
    l.chunks.push_back({e.begin_ns, static_cast<double>(e.end_ns - e.begin_ns) * 1e-9});
  }
  std::ranges::sort(order);  // stages are numbered as the engine first enters them
  std::vector<StageProfile> out;
  for (std::uint32_t s : order) {
    StageProfile p{.stage = log.stages[s], .wall = wall[s]};
    // A loop started inside another's chunk (a nested loop) is left out:
    // that chunk's time holds it already, and counted again it made the
    // work and the span twice what ran (office3.mgf's cluster tree, built
    // half by half in nested loops, issue 17).
    std::vector<std::pair<Interval, std::uint32_t>> by_start;
    for (const auto& [id, l] : loops[s]) by_start.push_back({{l.begin, -l.end}, id});
    std::ranges::sort(by_start);  // by start, the longer first
    std::int64_t reach = INT64_MIN;
    for (const auto& [span, id] : by_start) {
      if (-span.second <= reach) loops[s].erase(id);
      reach = std::max(reach, -span.second);
    }
    double in_loops = 0, chunk_work = 0, longest_sum = 0;
    std::vector<std::vector<double>> durations;
    for (auto& [id, l] : loops[s]) {
      in_loops += static_cast<double>(l.end - l.begin) * 1e-9;
      std::ranges::sort(l.chunks);  // in the order they started
      std::vector<double> d;
      double longest = 0;
      for (const auto& c : l.chunks) {
        d.push_back(c.second);
        chunk_work += c.second;
        longest = std::max(longest, c.second);
      }
      longest_sum += longest;
      durations.push_back(std::move(d));
    }
    p.serial = std::max(0.0, p.wall - in_loops);
    std::vector<Interval> loop_spans;
    for (const auto& [id, l] : loops[s]) loop_spans.push_back({l.begin, l.end});
    std::map<std::string, double> by_step;
    for (const Interval& span : spans[s])
      for (const auto& [name, seconds] : serial_steps(span, loop_spans, steps[s], log))
        by_step[name] += seconds;
    p.serial_steps.assign(by_step.begin(), by_step.end());
    std::ranges::stable_sort(p.serial_steps,
                             [](const auto& a, const auto& b) { return a.second > b.second; });
    p.work = p.serial + chunk_work;
    p.span = p.serial + longest_sum;
    for (int w : workers) {
      double t = p.serial;
      for (const auto& d : durations) t += greedy_makespan(d, w);
      p.predicted.push_back(t);
    }
    out.push_back(std::move(p));
  }
  return out;
}

}  // namespace rad::parallel
