// smooth_one SETUP LOG: smooths a log and prints the last state's estimate.
#include <iostream>

#include "problems/log.h"
#include "problems/setup.h"
#include "solver/batch_smoother.h"

int main(int argc, char** argv) {
  if (argc != 3) return std::cerr << "usage: smooth_one SETUP LOG\n", 2;
  fgs::Setup setup;
  std::vector<fgs::Measurement> rows;
  fgs::SmootherResult result;
  fgs::Status s = fgs::LoadSetup(argv[1], &setup);
  if (s.ok()) s = fgs::ReadLog(argv[2], setup, &rows);
  if (s.ok()) s = fgs::SmoothLog(setup, rows, argv[2], {}, &result);
  if (!s.ok()) return std::cerr << s.message() << "\n", 1;
  std::cout << result.num_states << " states, last at t=" << result.t.back()
            << ": " << result.x.back().transpose() << "\n";
  return result.converged ? 0 : 1;
}
