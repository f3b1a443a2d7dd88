#include "solver/mpi/mpi_exchange.h"

#include <mpi.h>

#include <cstdlib>
#include <memory>

#include "glog/logging.h"

namespace fgs {

MpiExchange::MpiExchange() {
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
}

void MpiExchange::AllGather(const std::vector<double>& mine,
                            std::vector<double>* all) const {
  const int count = static_cast<int>(mine.size());
  std::vector<int> counts(size_), displs(size_, 0);
  MPI_Allgather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, MPI_COMM_WORLD);
  long total = 0;
  for (int r = 0; r < size_; ++r) {
    displs[r] = static_cast<int>(total);
    total += counts[r];
  }
  CHECK_LE(total, 2147483647L) << "an exchange of more than 2^31 values";
  all->resize(static_cast<size_t>(total));
  MPI_Allgatherv(mine.data(), count, MPI_DOUBLE, all->data(), counts.data(),
                 displs.data(), MPI_DOUBLE, MPI_COMM_WORLD);
}

void MpiExchange::AllGatherText(const std::string& mine,
                                std::vector<std::string>* all) const {
  const int count = static_cast<int>(mine.size());
  std::vector<int> counts(size_), displs(size_, 0);
  MPI_Allgather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, MPI_COMM_WORLD);
  int total = 0;
  for (int r = 0; r < size_; ++r) {
    displs[r] = total;
    total += counts[r];
  }
  std::string buffer(static_cast<size_t>(total), '\0');
  MPI_Allgatherv(mine.data(), count, MPI_CHAR, &buffer[0], counts.data(),
                 displs.data(), MPI_CHAR, MPI_COMM_WORLD);
  all->assign(size_, std::string());
  for (int r = 0; r < size_; ++r) {
    (*all)[r] = buffer.substr(displs[r], counts[r]);
  }
}

bool StartedByMpiLauncher() {
  for (const char* name :
       {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"}) {
    if (std::getenv(name) != nullptr) return true;
  }
  return false;
}

MpiSession::MpiSession(int* argc, char*** argv) {
  if (!StartedByMpiLauncher()) return;
  MPI_Init(argc, argv);
  exchange_ = std::make_unique<MpiExchange>();
}

MpiSession::~MpiSession() {
  if (exchange_ != nullptr) MPI_Finalize();
}

}  // namespace fgs
