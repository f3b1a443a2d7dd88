// The Exchange (core/exchange.h) over MPI, for programs started by mpirun:
// Debian's OpenMPI, on one machine or under a cluster's scheduler.
//
// MpiSession initialises MPI only when the process was started by mpirun
// (or srun: it finds the launcher's rank variables), so that a program
// run on its own stays one plain process, with no MPI start-up cost.

#ifndef FGS_SOLVER_MPI_MPI_EXCHANGE_H_
#define FGS_SOLVER_MPI_MPI_EXCHANGE_H_

#include <memory>
#include <string>
#include <vector>

#include "solver/core/exchange.h"

namespace fgs {

class MpiExchange : public Exchange {
 public:
  MpiExchange();  // MPI_COMM_WORLD; MPI must be initialised
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  void AllGather(const std::vector<double>& mine,
                 std::vector<double>* all) const override;
  void AllGatherText(const std::string& mine,
                     std::vector<std::string>* all) const override;

 private:
  int rank_ = 0;
  int size_ = 1;
};

class MpiSession {
 public:
  // Initialises MPI if the process was started by an MPI launcher.
  MpiSession(int* argc, char*** argv);
  ~MpiSession();  // MPI_Finalize
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;

  // Null when not started by a launcher (one plain process).
  const Exchange* exchange() const { return exchange_.get(); }
  int rank() const { return exchange_ ? exchange_->rank() : 0; }
  int size() const { return exchange_ ? exchange_->size() : 1; }

 private:
  std::unique_ptr<MpiExchange> exchange_;
};

// True when the process was started by mpirun, mpiexec or srun.
bool StartedByMpiLauncher();

}  // namespace fgs

#endif  // FGS_SOLVER_MPI_MPI_EXCHANGE_H_
