// States from a table of estimates or a truth (t,x1..xn): the start that
// `--initial_guess=FILE` gives, and the tests' start from the truth.

#ifndef FGS_PROBLEMS_STATE_INTERPOLATION_H_
#define FGS_PROBLEMS_STATE_INTERPOLATION_H_

#include "problems/factor_graph.h"
#include "problems/status.h"
#include "problems/trajectory.h"

namespace fgs {

// An error, naming the table's first line, unless it gives every one of
// the graph's state columns.
Status CheckGivesEveryState(const StateTable& table, int dim);

// Sets every state of the graph from the table: linearly interpolated
// between its rows (angles along the shorter arc), and the motion model's
// mean from its first (last) row before (after) it. Biases and scales keep
// their values.
void SetStatesFromTable(const StateTable& table, FactorGraph* graph);

}  // namespace fgs

#endif  // FGS_PROBLEMS_STATE_INTERPOLATION_H_
