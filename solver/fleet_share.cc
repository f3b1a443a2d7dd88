#include "solver/fleet_share.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "glog/logging.h"

namespace fgs {

std::vector<int> SplitLogs(const std::vector<int64_t>& rows, int ranks) {
  const int n = static_cast<int>(rows.size());
  CHECK_GE(ranks, 1);
  CHECK_LE(ranks, n);
  std::vector<double> prefix(n + 1, 0.0);
  for (int i = 0; i < n; ++i) {
    prefix[i + 1] =
        prefix[i] + static_cast<double>(std::max<int64_t>(rows[i], 1));
  }
  std::vector<int> first(ranks + 1, n);
  first[0] = 0;
  for (int r = 1; r < ranks; ++r) {
    const double target = prefix[n] * r / ranks;
    // The cut nearest the target, leaving a log for this run and each later.
    int best = first[r - 1] + 1;
    for (int c = best; c <= n - (ranks - r); ++c) {
      if (std::abs(prefix[c] - target) < std::abs(prefix[best] - target)) {
        best = c;
      }
      if (prefix[c] > target) break;
    }
    first[r] = best;
  }
  return first;
}

void ShareOfLogs(const std::vector<std::string>& log_paths,
                 const Exchange* exchange, int* begin, int* end) {
  const int n = static_cast<int>(log_paths.size());
  *begin = 0;
  *end = n;
  if (exchange == nullptr || exchange->size() == 1) return;
  // The files' sizes stand for their rows (the logs share one setup, so a
  // row takes about the same bytes in each), without reading them twice.
  // Rank 0's, so that every rank makes the same split.
  std::vector<double> sizes;
  if (exchange->rank() == 0) {
    for (const std::string& path : log_paths) {
      std::error_code error;
      const std::uintmax_t bytes = std::filesystem::file_size(path, error);
      sizes.push_back(error ? 0.0 : static_cast<double>(bytes));
    }
  }
  std::vector<double> all;
  exchange->AllGather(sizes, &all);
  CHECK_EQ(all.size(), static_cast<size_t>(n));
  const std::vector<int64_t> rows(all.begin(), all.end());
  const int ranks = exchange->size();
  const std::vector<int> first = SplitLogs(rows, std::min(ranks, n));
  const int r = exchange->rank();
  *begin = r < static_cast<int>(first.size()) - 1 ? first[r] : n;
  *end = r < static_cast<int>(first.size()) - 1 ? first[r + 1] : n;
}

Status LoadFleetShare(const Setup& setup,
                      const std::vector<std::string>& log_paths,
                      const std::vector<std::string>& truth_paths,
                      const Exchange* exchange,
                      std::vector<CalibrationLog>* logs, FleetShare* share,
                      int num_threads) {
  *share = FleetShare();
  share->exchange = exchange;
  share->num_logs = static_cast<int>(log_paths.size());
  if (exchange == nullptr || exchange->size() == 1) {
    return LoadCalibrationLogs(setup, log_paths, truth_paths, logs,
                               num_threads);
  }
  const int ranks = exchange->size();
  const int n = static_cast<int>(log_paths.size());
  if (ranks > n) {
    return Status::Error("mpirun -np " + std::to_string(ranks) + " over " +
                         std::to_string(n) +
                         " log(s): give at most one rank per log");
  }
  int begin = 0, end = 0;
  ShareOfLogs(log_paths, exchange, &begin, &end);
  share->first_log = begin;
  const std::vector<std::string> own_logs(log_paths.begin() + begin,
                                          log_paths.begin() + end);
  std::vector<std::string> own_truths;
  if (!truth_paths.empty()) {
    if (truth_paths.size() != log_paths.size()) {
      return LoadCalibrationLogs(setup, log_paths, truth_paths, logs,
                                 num_threads);
    }
    own_truths.assign(truth_paths.begin() + begin, truth_paths.begin() + end);
  }
  return AgreeOnStatus(
      exchange,
      LoadCalibrationLogs(setup, own_logs, own_truths, logs, num_threads));
}

}  // namespace fgs
