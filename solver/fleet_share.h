// A fleet's logs spread over MPI ranks (fgs_calibrate and fgs_smooth
// --logs under mpirun; docs/fleet.md): each rank takes a contiguous run of
// the logs, balanced by their row counts, and reads only those.

#ifndef FGS_SOLVER_FLEET_SHARE_H_
#define FGS_SOLVER_FLEET_SHARE_H_

#include <cstdint>
#include <string>
#include <vector>

#include "problems/setup.h"
#include "problems/status.h"
#include "solver/calibrator.h"
#include "solver/core/exchange.h"

namespace fgs {

// The first log of each of `ranks` contiguous runs, and the end (ranks + 1
// values): each run at least one log, the cuts where the running total of
// rows comes closest to r / ranks of the whole. ranks <= rows.size().
// (rows: any weight proportional to them.)
std::vector<int> SplitLogs(const std::vector<int64_t>& rows, int ranks);

// This rank's run of the logs, [*begin, *end), balanced by their rows
// (SplitLogs), the files' sizes standing for them (one setup: about the
// same bytes a row); a file that cannot be read counts as one, and its
// reader says why. All logs without an exchange. Collective: rank 0's sizes
// for every rank.
void ShareOfLogs(const std::vector<std::string>& log_paths,
                 const Exchange* exchange, int* begin, int* end);

// Reads this rank's logs and truths (LoadCalibrationLogs, on num_threads
// threads) and fills *share. Without an exchange, or on one rank, every
// log. Every rank gets the same status: a bad row in any rank's log fails
// them all, naming its file and line. Collective.
Status LoadFleetShare(const Setup& setup,
                      const std::vector<std::string>& log_paths,
                      const std::vector<std::string>& truth_paths,
                      const Exchange* exchange,
                      std::vector<CalibrationLog>* logs, FleetShare* share,
                      int num_threads = 1);

}  // namespace fgs

#endif  // FGS_SOLVER_FLEET_SHARE_H_
