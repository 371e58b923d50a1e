// What a trace (parallel/trace.h) says about scaling, the way Cilkview
// reads a program: per stage its work (all its time on any worker: the
// serial part plus every chunk), its span (the serial part plus the
// longest chunk of each loop: what no number of workers can shorten) and
// their ratio, the parallelism; and the stage's time on P workers
// predicted by scheduling each loop's chunks greedily (each, in recorded
// order, to the worker free first) after the serial part.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "parallel/trace.h"

namespace rad::parallel {

struct StageProfile {
  std::string stage;
  double wall = 0, serial = 0, work = 0, span = 0;  // seconds
  std::vector<double> predicted;                    // per entry of `workers`
  // The serial part by the innermost step (TraceSpan) around each stretch
  // of it, largest first; "" for none.
  std::vector<std::pair<std::string, double>> serial_steps;
  double parallelism() const { return span > 0 ? work / span : 1.0; }
};

// The makespan of chunks of these durations, in this order, each given to
// the worker free first (list scheduling; ties to the lowest worker).
double greedy_makespan(const std::vector<double>& durations, int workers);

// Per stage (in the order the engine entered them): the serial part is the stage's
// wall time outside its loops' spans (first chunk's start to last chunk's
// end, loops taken in turn).
std::vector<StageProfile> profile(const TraceLog& log, const std::vector<int>& workers);

}  // namespace rad::parallel
