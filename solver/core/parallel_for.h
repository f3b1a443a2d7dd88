// Runs fn(0) .. fn(n - 1) on up to num_threads threads (the caller's among
// them), each index once, handed out in order as threads come free. With
// one thread, or one index, it is a plain loop on the caller's thread.
//
// The solver core uses it over the parts of a partitioned problem (one
// log's blocks each, core/linearizer.h): every index writes only its own
// part's memory, and what is summed over parts is summed afterwards in part
// order, so the results are the same, bit for bit, at every thread count.

#ifndef FGS_SOLVER_CORE_PARALLEL_FOR_H_
#define FGS_SOLVER_CORE_PARALLEL_FOR_H_

#include <functional>

namespace fgs {

void ParallelFor(int num_threads, int n, const std::function<void(int)>& fn);

}  // namespace fgs

#endif  // FGS_SOLVER_CORE_PARALLEL_FOR_H_
