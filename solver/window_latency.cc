#include "solver/window_latency.h"

#include <algorithm>
#include <cmath>

namespace fgs {
namespace {

constexpr double kLow = 1e-8;    // seconds: the first bin's lower edge
constexpr double kRatio = 1.01;  // bin width
const double kLogRatio = std::log(kRatio);
const int kNumBins =
    static_cast<int>(std::ceil(std::log(1e2 / kLow) / kLogRatio)) + 2;

int BinOf(double seconds) {
  if (!(seconds > kLow)) return 0;
  const int b = 1 + static_cast<int>(std::log(seconds / kLow) / kLogRatio);
  return std::min(b, kNumBins - 1);
}

// The geometric centre of bin b (b >= 1).
double CentreOf(int b) { return kLow * std::exp((b - 0.5) * kLogRatio); }

}  // namespace

LatencyHistogram::LatencyHistogram() : bins_(kNumBins, 0) {}

void LatencyHistogram::Add(double seconds) {
  if (!(seconds >= 0.0)) seconds = 0.0;
  ++bins_[BinOf(seconds)];
  if (count_ == 0 || seconds < min_) min_ = seconds;
  if (count_ == 0 || seconds > max_) max_ = seconds;
  ++count_;
  sum_ += seconds;
}

double LatencyHistogram::Quantile(double q) const {
  if (count_ == 0) return 0.0;
  q = std::clamp(q, 0.0, 1.0);
  // The smallest bin whose cumulative count reaches ceil(q n) (at least 1).
  const int64_t rank =
      std::max<int64_t>(1, static_cast<int64_t>(std::ceil(q * count_)));
  int64_t cumulative = 0;
  for (int b = 0; b < kNumBins; ++b) {
    cumulative += bins_[b];
    if (cumulative >= rank) {
      const double centre = b == 0 ? kLow : CentreOf(b);
      return std::clamp(centre, min_, max_);
    }
  }
  return max_;
}

}  // namespace fgs
