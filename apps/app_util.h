// What every program shares: flag checks, one-line errors, glog set-up.

#ifndef FGS_APPS_APP_UTIL_H_
#define FGS_APPS_APP_UTIL_H_

#include <memory>
#include <string>
#include <vector>

#include "problems/status.h"
#include "solver/core/exchange.h"
#include "solver/core/fit_report.h"
#include "solver/core/progress.h"

namespace fgs {

// Parses flags (gflags: unknown flags are an error) and sets up glog to
// write to stderr. usage is the --help text's first paragraph.
void InitProgram(const char* usage, int* argc, char*** argv);

// Prints "<program>: error: <message>" on one line and returns 1.
int Fail(const Status& status);

// An error unless every flag named has a non-empty value.
Status RequireFlags(
    const std::vector<std::pair<std::string, std::string>>& flags);

// "<program>: warning: <message>" on stderr.
void Warn(const std::string& message);

// Progress lines for long runs on stderr, "<program>: [3.1 s] solving:
// iteration 12, cost ..." (core/progress.h), at most one a period; silent
// when quiet.
Progress* ProgramProgress(bool quiet, double period_seconds = 2.0);

// The ranks of an MPI run (docs/fleet.md): under mpirun, in an MPI build,
// MPI runs while this lives (solver/mpi/mpi_exchange.h), and on every rank
// but 0 Fail and Warn print nothing and glog only errors (every rank
// reaches the same verdicts; rank 0 says them). Else one plain process:
// exchange() is null.
class ProgramRanks {
 public:
  ProgramRanks(int* argc, char*** argv);
  ~ProgramRanks();
  const Exchange* exchange() const { return exchange_; }
  int rank() const { return exchange_ != nullptr ? exchange_->rank() : 0; }

 private:
  struct Session;
  std::unique_ptr<Session> session_;
  const Exchange* exchange_ = nullptr;
};

// The fit report's lines on stdout (indented), and its warnings.
void PrintFit(const FitReport& fit);

// An error if any positional arguments remain.
Status NoPositionalArguments(int argc, char** argv);

// Checked before any work, so that a run does not fail at its end, or
// after writing its first output: an error if an output (flag name, path;
// empty paths are skipped) is a directory, lies in a folder that does not
// exist or cannot be written, or is the same file as an input or another
// output (--out=log.csv would replace the log with the estimates).
Status CheckOutputs(
    const std::vector<std::pair<std::string, std::string>>& inputs,
    const std::vector<std::pair<std::string, std::string>>& outputs);

}  // namespace fgs

#endif  // FGS_APPS_APP_UTIL_H_
