// libFuzzer target for the setup parser: ParseSetup on arbitrary bytes must
// return a Status, never crash, hang or leak; and a setup it accepts must
// survive the round trip through SetupToYaml unchanged.

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <iostream>
#include <string>

#include "problems/setup.h"

namespace {

bool SameMatrix(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() && a == b;
}

// The fields SetupToYaml writes, compared exactly (it prints 17 digits).
bool SameSetup(const fgs::Setup& a, const fgs::Setup& b) {
  if (a.motion != b.motion || a.motion_noise != b.motion_noise ||
      a.time_resolution != b.time_resolution || a.prior_t != b.prior_t ||
      !SameMatrix(a.prior_mean, b.prior_mean) ||
      !SameMatrix(a.prior_cov, b.prior_cov) ||
      a.sensors.size() != b.sensors.size()) {
    return false;
  }
  for (size_t i = 0; i < a.sensors.size(); ++i) {
    const fgs::SensorSpec& s = a.sensors[i];
    const fgs::SensorSpec& t = b.sensors[i];
    if (s.name != t.name || s.type != t.type || !SameMatrix(s.R, t.R) ||
        s.position != t.position || s.bias.model != t.bias.model ||
        s.scale.model != t.scale.model || s.loss.type != t.loss.type ||
        s.gate != t.gate || s.rate != t.rate) {
      return false;
    }
  }
  return true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  fgs::Setup setup;
  if (!fgs::ParseSetup(text, "fuzz.yaml", &setup).ok()) return 0;
  const std::string yaml = fgs::SetupToYaml(setup);
  fgs::Setup again;
  const fgs::Status s = fgs::ParseSetup(yaml, "roundtrip.yaml", &again);
  if (!s.ok() || !SameSetup(setup, again)) {
    std::cerr << "round trip failed: " << s.message() << "\n" << yaml;
    std::abort();
  }
  return 0;
}
