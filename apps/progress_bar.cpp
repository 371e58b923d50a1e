#include "apps/progress_bar.h"

#include <unistd.h>

#include <cstdio>

namespace rad::app {

ProgressBar::ProgressBar(bool enabled) : enabled_(enabled && ::isatty(STDERR_FILENO)) {}
ProgressBar::~ProgressBar() {
  clear();
}

void ProgressBar::update(std::string_view stage, double fraction) {
  if (!enabled_) return;
  if (stage != stage_) {
    stage_ = std::string(stage);
    last_percent_ = -1;
    stage_start_ = std::chrono::steady_clock::now();
  }
  const int percent = static_cast<int>(fraction * 100.0);
  if (percent == last_percent_) return;
  last_percent_ = percent;
  constexpr int kWidth = 40;
  const int filled = percent * kWidth / 100;
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - stage_start_).count();
  std::string bar(static_cast<std::size_t>(filled), '#');
  bar.resize(kWidth, '.');
  std::fprintf(stderr, "\r%-14s [%s] %3d%% %6.1fs", stage_.c_str(), bar.c_str(), percent, elapsed);
  std::fflush(stderr);
  drawn_ = true;
}

void ProgressBar::clear() {
  if (enabled_ && drawn_) {
    std::fprintf(stderr, "\r%80s\r", "");
    std::fflush(stderr);
    drawn_ = false;
  }
}

}  // namespace rad::app
