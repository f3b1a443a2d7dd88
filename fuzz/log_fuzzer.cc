// libFuzzer target for the log parser: the first byte picks a cv or a ct
// setup (every sensor type valid for it, with constant and random-walk
// biases and a scale), the rest is the log. ReadLog must return a Status;
// rows it accepts must build a factor graph and take the EKF/RTS initial
// guess without a crash (no CHECK may be reachable from a log).

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "fuzz/fuzz_file.h"
#include "problems/factor_graph.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "solver/initializer.h"

namespace {

// The sensor names of data/*/setup.yaml (so that pieces of their logs are
// seeds), plus the other types.
constexpr char kCvSetup[] = R"(state: cv
motion: {q: 0.5}
prior: {t: 0, mean: [0, 0, 1, 1], std: [2, 2, 1, 1]}
sensors:
  gnss: {type: gnss_position, R: [[4, 0.5], [0.5, 3]], bias: {model: constant, prior_std: [5, 5]}}
  radar: {type: range_bearing, position: [10, -5], std: [0.5, 0.01]}
  beacon_a: {type: range, position: [1, 1], std: [0.3], scale: {model: constant, prior_std: [0.1]}}
  beacon_b: {type: range, position: [60, 0], std: [0.3]}
  beacon_c: {type: range, position: [30, 50], std: [0.3], loss: {type: tukey, scale: 2}}
  compass: {type: bearing, std: [0.02], loss: {type: huber, scale: 2}}
  wheel: {type: speed, std: [0.1], bias: {model: random_walk, q: 1.0e-4, prior_std: [0.1]}}
  odo: {type: distance, std: [0.2], scale: {model: constant, value: [0.01]}}
)";

constexpr char kCtSetup[] = R"(state: ct
motion: {q_speed: 0.05, q_turn_rate: 0.002}
prior: {t: 0, mean: [0, 0, 8, 0.5, 0.05], std: [2, 2, 0.5, 0.1, 0.02]}
sensors:
  gnss: {type: gnss_position, std: [2, 2]}
  gyro: {type: yaw_rate, std: [0.005], bias: {model: random_walk, q: 1.0e-6, prior_std: [0.02]}}
  turn: {type: heading_change, std: [0.01], bias: {model: constant, prior_std: [0.01]}}
  wheel: {type: speed, std: [0.1], scale: {model: constant, prior_std: [0.05]}}
  odo: {type: distance, std: [0.2]}
  radar: {type: range_bearing, std: [0.5, 0.01], loss: {type: cauchy, scale: 1}}
)";

const fgs::Setup& LoadFixedSetup(bool ct) {
  static fgs::Setup setups[2];
  static bool loaded = false;
  if (!loaded) {
    if (!fgs::ParseSetup(kCvSetup, "cv.yaml", &setups[0]).ok() ||
        !fgs::ParseSetup(kCtSetup, "ct.yaml", &setups[1]).ok()) {
      std::abort();
    }
    loaded = true;
  }
  return setups[ct ? 1 : 0];
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static fgs::FuzzFile file;
  const fgs::Setup& setup = LoadFixedSetup(data[0] & 1);
  const std::string& path = file.Write(data + 1, size - 1);
  std::vector<fgs::Measurement> rows;
  if (!fgs::ReadLog(path, setup, &rows).ok()) return 0;
  if (rows.size() > 500) return 0;  // keep each input fast
  fgs::FactorGraph graph;
  if (!fgs::BuildFactorGraph(setup, rows, path, &graph).ok()) return 0;
  fgs::InitializeStates(fgs::InitialGuess::kSmoother, &graph);
  return 0;
}
