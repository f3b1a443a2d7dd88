#include "solver/core/progress.h"

#include <cstdio>

namespace fgs {

Progress::Progress(Sink sink, double period_seconds)
    : sink_(std::move(sink)),
      period_(period_seconds),
      start_(Clock::now()),
      last_(start_) {}

double Progress::elapsed() const {
  return std::chrono::duration<double>(Clock::now() - start_).count();
}

void Progress::Update(const std::string& phase,
                      const std::function<std::string()>& detail) {
  if (!sink_) return;
  const Clock::time_point now = Clock::now();
  if (std::chrono::duration<double>(now - last_).count() < period_) return;
  last_ = now;
  char stamp[32];
  std::snprintf(stamp, sizeof(stamp), "[%.1f s] ", elapsed());
  sink_(std::string(stamp) + phase + ": " + detail());
}

}  // namespace fgs
