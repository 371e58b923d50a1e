// A progress bar on stderr, drawn only when stderr is a terminal.
#pragma once

#include <chrono>
#include <string>
#include <string_view>

namespace rad::app {

class ProgressBar {
 public:
  explicit ProgressBar(bool enabled);
  ~ProgressBar();
  void update(std::string_view stage, double fraction);
  void clear();

 private:
  bool enabled_;
  std::string stage_;
  int last_percent_ = -1;
  bool drawn_ = false;
  std::chrono::steady_clock::time_point stage_start_;
};

}  // namespace rad::app
