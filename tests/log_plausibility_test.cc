// Values no sensor can report are rejected when the log is read, naming the
// file, the line and the value (problems/log.cc, docs/formats.md).

#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

// Reads a log of `csv` (its header and rows) with a cv setup of these
// sensors (YAML lines under `sensors:`).
Status ReadWith(const std::string& sensors, const std::string& csv) {
  Setup setup;
  const Status parsed = ParseSetup(
      "state: cv\nmotion: {q: 1}\n"
      "prior: {t: 0, mean: [0, 0, 0, 0], std: [1, 1, 1, 1]}\n"
      "sensors:\n" +
          sensors,
      "s.yaml", &setup);
  EXPECT_TRUE(parsed.ok()) << parsed.message();
  const std::string path = testing::MakeTempDir() + "/log.csv";
  testing::WriteText(path, csv);
  std::vector<Measurement> out;
  return ReadLog(path, setup, &out);
}

Status Read(const std::string& rows) {
  return ReadWith(
      "  radar: {type: range_bearing, position: [0, 0], std: [0.5, 0.01]}\n"
      "  gnss: {type: gnss_position, std: [1, 1]}\n",
      "t,sensor,y1,y2\n" + rows);
}

// A beacon with a noise std of 0.1 and this bias entry (", bias: {...}").
Status ReadRange(const std::string& bias, const std::string& rows) {
  return ReadWith(
      "  beacon: {type: range, position: [0, 0], std: 0.1" + bias + "}\n",
      "t,sensor,y1\n" + rows);
}

// y = (1 + k) |d| + b + e: a negative offset, and the noise, let a range
// read below zero near the sensor, down to the offset's lowest plausible
// value less 6 noise stds; with a free offset any value may be a reading.
TEST(LogPlausibility, NegativeRangesWithinTheOffsetAndTheNoiseAreReadings) {
  EXPECT_TRUE(ReadRange("", "1,beacon,-0.55\n").ok());
  EXPECT_FALSE(ReadRange("", "1,beacon,-0.65\n").ok());
  // An offset of -1 known to 0.1: down to -1 - 0.6 - 0.6.
  const std::string prior =
      ", bias: {model: constant, value: [-1], prior_std: [0.1]}";
  EXPECT_TRUE(ReadRange(prior, "1,beacon,-2.1\n").ok());
  const Status s = ReadRange(prior, "1,beacon,-2.3\n");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("lowest plausible reading is -2.2)"),
            std::string::npos)
      << s.message();
  // Held at -1: down to -1.6.
  const std::string held = ", bias: {model: constant, value: [-1]}";
  EXPECT_TRUE(ReadRange(held, "1,beacon,-1.5\n").ok());
  EXPECT_FALSE(ReadRange(held, "1,beacon,-1.7\n").ok());
  // Estimated without a prior, or a random walk: no floor.
  EXPECT_TRUE(ReadRange(", bias: {model: constant}", "1,beacon,-50\n").ok());
  EXPECT_TRUE(ReadRange(", bias: {model: random_walk, q: 0.01, "
                        "prior_std: [0.1]}",
                        "1,beacon,-50\n")
                  .ok());
}

TEST(LogPlausibility, ImpossibleValuesNameTheLineAndTheValue) {
  EXPECT_TRUE(Read("1,radar,10,0.5\n2,gnss,1e6,-3\n").ok());
  Status s = Read("1,radar,10,0.5\n2,radar,10,1e300\n");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("log.csv:3: value y2 '1e300'"), std::string::npos)
      << s.message();
  EXPECT_NE(s.message().find("angle beyond 4 turns"), std::string::npos);
  // A range below zero by more than 6 noise stds (0.5 m here) and the
  // offset: no reading.
  s = Read("1,radar,-3.5,0.5\n");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("log.csv:2: value y1 '-3.5'"), std::string::npos)
      << s.message();
  EXPECT_NE(s.message().find("negative range"), std::string::npos);
  EXPECT_NE(s.message().find("lowest plausible reading is -3)"),
            std::string::npos)
      << s.message();
  // Within the noise: a reading near the sensor.
  EXPECT_TRUE(Read("1,radar,-2.9,0.5\n").ok());
  s = Read("1,gnss,3e9,0\n");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("beyond 1e9"), std::string::npos) << s.message();
  // A bearing of a few turns is still an angle a sensor may report.
  EXPECT_TRUE(Read("1,radar,10,12.0\n").ok());
}

}  // namespace
}  // namespace fgs
