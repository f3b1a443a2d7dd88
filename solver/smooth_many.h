// Batch-smoothing a fleet of logs with one setup (fgs_smooth --logs,
// docs/fleet.md): each log is read, smoothed (solver/batch_smoother.h) and
// written on its own, num_threads logs at a time, into one folder as
// <stem>.csv (and <stem>.biases.csv).
//
// The logs are independent and each solve runs on one thread, so what is
// written does not depend on the number of threads: the same files, byte
// for byte. A log that fails (a bad row, a solve that does not converge
// without allow_unconverged, an output that cannot be written) gets its
// one-line error in its result and no output; the other logs are still
// smoothed and written. Problems of the fleet itself (two logs with the
// same stem, an output that would overwrite an input, a missing output
// folder's parent) are found before any log is read, and then nothing is
// written.

#ifndef FGS_SOLVER_SMOOTH_MANY_H_
#define FGS_SOLVER_SMOOTH_MANY_H_

#include <string>
#include <vector>

#include "problems/path_list.h"
#include "problems/setup.h"
#include "problems/status.h"
#include "solver/batch_smoother.h"
#include "solver/core/exchange.h"
#include "solver/core/progress.h"

namespace fgs {

struct SmoothManyOptions {
  // For every log. Its num_threads and progress are not used: each solve
  // runs on one thread, silently; initial_states must be null (a table of
  // states is one log's start).
  SmootherOptions smoother;
  int num_threads = 1;  // logs smoothed at once, 1 to 64
  std::string out_dir;  // created if missing (its parent must exist)
  // Also <stem>.biases.csv, in fgs_smooth --biases_out's format.
  bool write_biases = false;
  // Other inputs (the setup): an output that is one of them is an error.
  std::vector<std::string> other_inputs;
  // "smoothing: 3 of 8 logs done" lines for long runs; null: none.
  Progress* progress = nullptr;
  // MPI ranks (core/exchange.h): each smooths and writes a contiguous run
  // of the logs, balanced by their rows (fleet_share.h), and every rank
  // gets every log's result. Collective. Null: every log here.
  const Exchange* exchange = nullptr;
};

// One log's outcome. Counts are -1, and converged false, where the log did
// not get that far.
struct LogSmoothing {
  std::string log;        // its path
  std::string where;      // where it was listed ("logs.txt:3")
  std::string estimates;  // the output paths
  std::string biases;     // empty without write_biases
  Status status;          // Ok, or the log's one-line error
  int rows = -1;
  int states = -1;
  int iterations = -1;
  bool solved = false;  // the solver ran: converged and final_cost are set
  bool converged = false;
  double final_cost = 0.0;
  double seconds = 0.0;  // wall time of this log, reading to writing
  bool written = false;
  // Lines for the user about this log: gated rows, rows the start held
  // back.
  std::vector<std::string> notes;
  // Warnings: an unconverged result written (allow_unconverged), the fit
  // report's (a group outside its chi-square range).
  std::vector<std::string> warnings;
};

// The output paths of each log in out_dir, in list order: an error, naming
// both logs and where they were listed, if two logs would write the same
// file (the same stem, or a stem that is another's "<stem>.biases"), or if
// an output is one of the logs or other_inputs.
Status FleetOutputPaths(const PathList& logs, const std::string& out_dir,
                        bool write_biases,
                        const std::vector<std::string>& other_inputs,
                        std::vector<std::string>* estimates,
                        std::vector<std::string>* biases);

// Smooths every log; results in list order. The status is an error only for
// a problem of the fleet (FleetOutputPaths, the options, the output
// folder), before anything is read or written; each log's own failure is in
// its result.
Status SmoothMany(const Setup& setup, const PathList& logs,
                  const SmoothManyOptions& options,
                  std::vector<LogSmoothing>* results);

// The summary: a header and one line per log, in list order (log, rows,
// states, iterations, converged, final cost, seconds; a failed log's line
// ends with "FAILED: " and its error).
std::vector<std::string> SummaryTable(const std::vector<LogSmoothing>& results);

// The number of results that failed.
int CountFailed(const std::vector<LogSmoothing>& results);

}  // namespace fgs

#endif  // FGS_SOLVER_SMOOTH_MANY_H_
