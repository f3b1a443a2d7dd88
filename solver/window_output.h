// Streams estimates to a CSV file as a sliding window produces them, in the
// format of WriteEstimates (problems/trajectory.h): `t,x1..xn,P11,P12,..,Pnn`.
// The rows go to a temporary file beside the target; Commit() renames it
// over the target, so that a reader never sees half a file and a run that
// fails leaves no output (and any earlier file of that name intact).

#ifndef FGS_SOLVER_WINDOW_OUTPUT_H_
#define FGS_SOLVER_WINDOW_OUTPUT_H_

#include <cstdio>
#include <string>

#include "problems/status.h"
#include "solver/sliding_window.h"

namespace fgs {

class EstimateStream {
 public:
  EstimateStream() = default;
  ~EstimateStream();  // removes the temporary file unless committed
  EstimateStream(const EstimateStream&) = delete;
  EstimateStream& operator=(const EstimateStream&) = delete;

  // Creates the temporary file and writes the header for n-state estimates.
  Status Open(const std::string& path, int n);
  Status Write(const WindowEstimate& estimate);
  // Flushes, syncs and renames the temporary file over the target.
  Status Commit();
  int64_t rows() const { return rows_; }

 private:
  Status Fault();
  std::string path_;
  std::string tmp_;
  std::FILE* file_ = nullptr;
  std::string line_;
  int n_ = 0;
  int64_t rows_ = 0;
};

}  // namespace fgs

#endif  // FGS_SOLVER_WINDOW_OUTPUT_H_
