// libFuzzer target for the truth and estimates parser: the first byte picks
// the state dimension the columns must fit (none, cv's 4 or ct's 5), the
// rest is the file. ReadStateTable must return a Status; a table it accepts
// must hold what it claims, and evaluating it against itself must not crash.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "fuzz/fuzz_file.h"
#include "problems/metrics.h"
#include "problems/trajectory.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static fgs::FuzzFile file;
  const int dims[3] = {-1, 4, 5};
  const int state_dim = dims[data[0] % 3];
  const std::string& path = file.Write(data + 1, size - 1);
  fgs::StateTable table;
  if (!fgs::ReadStateTable(path, state_dim, &table).ok()) return 0;
  // What a caller relies on.
  if (table.dim < 1 || (state_dim > 0 && table.dim != state_dim) ||
      table.t.empty() || table.x.size() != table.t.size() ||
      table.lines.size() != table.t.size() ||
      (table.has_cov && table.P.size() != table.t.size())) {
    std::abort();
  }
  for (size_t k = 0; k < table.t.size(); ++k) {
    if (!std::isfinite(table.t[k]) ||
        (k > 0 && !(table.t[k] > table.t[k - 1])) ||
        table.x[k].size() != table.dim) {
      std::abort();
    }
    for (const int c : table.columns) {
      if (c < 0 || c >= table.dim || !std::isfinite(table.x[k][c]))
        std::abort();
    }
  }
  fgs::Evaluation ev;
  (void)fgs::EvaluateEstimates(table, table, &ev);
  return 0;
}
