// Writes one simulated hard-family case for inspection:
//   make_hard_case FAMILY SEED DIR
// FAMILY is far_start, outage or plaza_like; plaza_like writes DIR/train and
// DIR/test.  See tests/hard_families.h for the families.

#include <cstdint>
#include <cstdio>
#include <exception>
#include <string>
#include <utility>
#include <vector>

#include "tests/hard_families.h"

namespace {

int Usage() {
  std::fprintf(stderr,
               "usage: make_hard_case far_start|outage|plaza_like SEED DIR\n");
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  using fgs::testing::HardCase;
  if (argc != 4) return Usage();
  const std::string family = argv[1];
  const std::string dir = argv[3];
  uint64_t seed = 0;
  try {
    size_t used = 0;
    seed = std::stoull(argv[2], &used);
    if (used != std::string(argv[2]).size()) return Usage();
  } catch (const std::exception&) {
    return Usage();
  }

  std::vector<std::pair<HardCase, std::string>> cases;
  if (family == "far_start") {
    cases.emplace_back(fgs::testing::MakeFarStartCase(seed), dir);
  } else if (family == "outage") {
    cases.emplace_back(fgs::testing::MakeOutageCase(seed), dir);
  } else if (family == "plaza_like") {
    auto [train, test] = fgs::testing::MakePlazaLikeCases(seed);
    cases.emplace_back(std::move(train), dir + "/train");
    cases.emplace_back(std::move(test), dir + "/test");
  } else {
    return Usage();
  }
  for (const auto& [c, out_dir] : cases) {
    if (!fgs::testing::WriteHardCase(c, out_dir)) {
      std::fprintf(stderr, "make_hard_case: cannot write %s\n",
                   out_dir.c_str());
      return 1;
    }
    std::printf("%s -> %s\n", c.name.c_str(), out_dir.c_str());
  }
  return 0;
}
