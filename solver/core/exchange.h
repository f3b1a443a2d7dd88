// How the parts of a partitioned problem (core/linearizer.h's Ordering) are
// spread over processes: MPI ranks under mpirun (parallel/mpi_exchange.h),
// each holding some logs' segments and a copy of the shared tail.
//
// The global order of the segments is rank 0's, then rank 1's, and so on
// (each rank holds a contiguous run of the logs). Whatever the solver sums
// over parts is gathered, one value list per segment, onto every rank and
// summed there in that order, with rank 0's tail last: every rank gets the
// same bits, and the same bits as one process holding every log. So every
// rank takes the same decisions and the same steps.
//
// A null Exchange is one process: the helpers below are then plain loops.

#ifndef FGS_SOLVER_CORE_EXCHANGE_H_
#define FGS_SOLVER_CORE_EXCHANGE_H_

#include <string>
#include <vector>

#include "problems/status.h"

namespace fgs {

class Exchange {
 public:
  virtual ~Exchange() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  // Every rank's values, concatenated in rank order (collective: every rank
  // calls it, in the same order as every other collective).
  virtual void AllGather(const std::vector<double>& mine,
                         std::vector<double>* all) const = 0;
  // Every rank's text, by rank.
  virtual void AllGatherText(const std::string& mine,
                             std::vector<std::string>* all) const = 0;
};

// Sums over the parts: k values per local segment (segments x k, in order)
// and k values of the tail. *out (k values) is the sum over every rank's
// segments in global order, then rank 0's tail. Collective.
void SumOverParts(const Exchange* exchange, int k,
                  const std::vector<double>& segments,
                  const std::vector<double>& tail, double* out);

// The values of every segment of every rank, in global order (each local
// segment gives its own, maybe empty, list): *all[s] for global segment s.
// Collective.
void GatherSegments(const Exchange* exchange,
                    const std::vector<std::vector<double>>& mine,
                    std::vector<std::vector<double>>* all);

// The first rank (lowest) for which `mine` is true, or -1 if none. Collective.
int FirstRankWith(const Exchange* exchange, bool mine);

// root's value on every rank. Collective.
double ValueOf(const Exchange* exchange, int root, double mine);
std::string TextOf(const Exchange* exchange, int root, const std::string& mine);

// The same status on every rank: ok if every rank's is, else the first
// failing rank's. Collective.
Status AgreeOnStatus(const Exchange* exchange, const Status& mine);

}  // namespace fgs

#endif  // FGS_SOLVER_CORE_EXCHANGE_H_
