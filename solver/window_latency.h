// Per-step latency statistics in constant memory: a histogram with
// logarithmic bins 1 % wide from 10 ns to 100 s, so that a run of any length
// gives its median and p99 to within 1 %, and its maximum exactly.

#ifndef FGS_SOLVER_WINDOW_LATENCY_H_
#define FGS_SOLVER_WINDOW_LATENCY_H_

#include <cstdint>
#include <vector>

namespace fgs {

class LatencyHistogram {
 public:
  LatencyHistogram();

  // Records one step that took `seconds`.
  void Add(double seconds);

  int64_t count() const { return count_; }
  double max() const { return max_; }
  double mean() const { return count_ > 0 ? sum_ / count_ : 0.0; }
  // The q-quantile (0 <= q <= 1) in seconds: the centre of the bin that
  // holds it, clamped to the observed range; 0 when empty.
  double Quantile(double q) const;

 private:
  std::vector<int64_t> bins_;
  int64_t count_ = 0;
  double sum_ = 0.0;
  double min_ = 0.0;
  double max_ = 0.0;
};

}  // namespace fgs

#endif  // FGS_SOLVER_WINDOW_LATENCY_H_
