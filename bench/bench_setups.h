// The benchmarks' setups (bench/setups/*.yaml), read from the source tree.

#ifndef FGS_BENCH_BENCH_SETUPS_H_
#define FGS_BENCH_BENCH_SETUPS_H_

#include <cstdio>
#include <cstdlib>
#include <string>

#include "problems/setup.h"

namespace fgs {

// bench/setups/NAME.yaml; aborts if it cannot be read (a broken checkout).
inline Setup LoadBenchSetup(const std::string& name) {
  Setup setup;
  const Status s = LoadSetup(
      std::string(FGS_SOURCE_DIR) + "/bench/setups/" + name + ".yaml", &setup);
  if (!s.ok()) {
    std::fprintf(stderr, "%s\n", s.message().c_str());
    std::abort();
  }
  return setup;
}

}  // namespace fgs

#endif  // FGS_BENCH_BENCH_SETUPS_H_
