// Progress lines for long runs: a phase and its state ("solving: iteration
// 14, cost 12345"), at most one line per period (2 s by default), the first
// one a period after the start, so that a short run prints nothing.

#ifndef FGS_SOLVER_CORE_PROGRESS_H_
#define FGS_SOLVER_CORE_PROGRESS_H_

#include <chrono>
#include <functional>
#include <string>

namespace fgs {

class Progress {
 public:
  using Sink = std::function<void(const std::string& line)>;
  // No sink: nothing is printed (and detail() is never called).
  explicit Progress(Sink sink = nullptr, double period_seconds = 2.0);

  // Prints "[ELAPSED s] PHASE: DETAIL" if a period has passed since the last
  // line; detail is only computed then.
  void Update(const std::string& phase,
              const std::function<std::string()>& detail);
  bool enabled() const { return static_cast<bool>(sink_); }
  double elapsed() const;

 private:
  using Clock = std::chrono::steady_clock;
  Sink sink_;
  double period_;
  Clock::time_point start_;
  Clock::time_point last_;
};

}  // namespace fgs

#endif  // FGS_SOLVER_CORE_PROGRESS_H_
