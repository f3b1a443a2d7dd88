// The measurement log: CSV rows `t,sensor,y1[,y2...]`, with an optional
// header line `t,sensor,...`, in any time order.

#ifndef FGS_PROBLEMS_LOG_H_
#define FGS_PROBLEMS_LOG_H_

#include <string>
#include <string_view>
#include <vector>

#include "problems/csv.h"
#include "problems/setup.h"
#include "problems/status.h"

namespace fgs {

struct Measurement {
  double t = 0.0;
  int sensor = -1;  // index into Setup::sensors
  int dim = 0;
  double y[2] = {0.0, 0.0};
  int line = 0;  // line in the log file
};

// Reads a log one row at a time, as data arrive (for the sliding window).
class LogReader {
 public:
  LogReader(const std::string& path, const Setup& setup);
  // The next row; false at the end or on a fault (see status()).
  bool Next(Measurement* m);
  const Status& status() const { return status_; }
  const std::string& path() const { return lines_.path(); }

 private:
  LineReader lines_;
  const Setup& setup_;
  Status status_;
  bool first_ = true;
  std::vector<std::string_view> fields_;  // of the current line
};

// Reads the whole log and sorts it by time (stable: rows at equal times keep
// their file order). Rejects rows before the prior's time and exact
// duplicates (same time, sensor and values), which are almost always a
// logging fault and would count the same information twice.
Status ReadLog(const std::string& path, const Setup& setup,
               std::vector<Measurement>* rows);

// Sorts rows by time and checks them as ReadLog does.
Status SortAndCheckRows(const std::string& path, const Setup& setup,
                        std::vector<Measurement>* rows);

// Writes rows as a log CSV (with header), atomically.
Status WriteLog(const std::string& path, const Setup& setup,
                const std::vector<Measurement>& rows);

}  // namespace fgs

#endif  // FGS_PROBLEMS_LOG_H_
