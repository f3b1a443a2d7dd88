// Simulated problems that several tests share: random linear cv + gnss logs
// (the Kalman filter is then the exact answer), gross errors injected into
// a log, and the hard families' cases read as fgs reads them.

#ifndef FGS_TESTS_TEST_PROBLEMS_H_
#define FGS_TESTS_TEST_PROBLEMS_H_

#include <cstdint>
#include <set>
#include <string>
#include <vector>

#include "problems/log.h"
#include "problems/setup.h"
#include "problems/status.h"
#include "tests/hard_families.h"

namespace fgs::testing {

struct LinearProblem {
  Setup setup;
  std::vector<Measurement> rows;  // in arrival order (here: time order)
};

enum class Bias { kNone, kConstant, kWalk };

// cv seen by one gnss receiver per entry of `biases`, each with a random
// correlated R and no bias, a constant bias or a random-walk bias (all with
// priors; the true biases drawn from them), at irregular times (gaps from 5
// ms to 1.5 s), a quarter of the rows at the time of the row before (the
// same or another receiver). Deterministic in the seed.
LinearProblem MakeLinearProblem(uint64_t seed, const std::vector<Bias>& biases,
                                int num_rows);

// The same, num_sensors receivers without bias.
LinearProblem MakeLinearProblem(uint64_t seed, int num_sensors, int num_rows);

// Moves `fraction` of the rows (drawn by the seed) by +-`sigmas` standard
// deviations of their sensor's noise in each component (angles wrapped).
// Returns the indices of the rows moved.
std::set<int> CorruptRows(const Setup& setup, uint64_t seed, double fraction,
                          double sigmas, std::vector<Measurement>* rows);

// A hard case's setup, parsed, and its log, written to dir/log.csv (its
// path in *log_path) and read back with ReadLog. An error names which of
// the two failed ("setup: ...", "log: ...").
Status ReadHardCase(const HardCase& c, const std::string& dir, Setup* setup,
                    std::vector<Measurement>* rows, std::string* log_path);

}  // namespace fgs::testing

#endif  // FGS_TESTS_TEST_PROBLEMS_H_
