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

Status Read(const std::string& rows) {
  Setup setup;
  EXPECT_TRUE(
      ParseSetup("state: cv\nmotion: {q: 1}\n"
                 "prior: {t: 0, mean: [0, 0, 0, 0], std: [1, 1, 1, 1]}\n"
                 "sensors:\n"
                 "  radar: {type: range_bearing, position: [0, 0], "
                 "std: [0.5, 0.01]}\n"
                 "  gnss: {type: gnss_position, std: [1, 1]}\n",
                 "s.yaml", &setup)
          .ok());
  const std::string path = testing::MakeTempDir() + "/log.csv";
  testing::WriteText(path, "t,sensor,y1,y2\n" + rows);
  std::vector<Measurement> out;
  return ReadLog(path, setup, &out);
}

TEST(LogPlausibility, ImpossibleValuesNameTheLineAndTheValue) {
  EXPECT_TRUE(Read("1,radar,10,0.5\n2,gnss,1e6,-3\n").ok());
  Status s = Read("1,radar,10,0.5\n2,radar,10,1e300\n");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("log.csv:3: value y2 '1e300'"), std::string::npos)
      << s.message();
  EXPECT_NE(s.message().find("angle beyond 4 turns"), std::string::npos);
  s = Read("1,radar,-2,0.5\n");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("log.csv:2: value y1 '-2'"), std::string::npos)
      << s.message();
  EXPECT_NE(s.message().find("negative range"), std::string::npos);
  s = Read("1,gnss,3e9,0\n");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("beyond 1e9"), std::string::npos) << s.message();
  // A bearing of a few turns is still an angle a sensor may report.
  EXPECT_TRUE(Read("1,radar,10,12.0\n").ok());
}

}  // namespace
}  // namespace fgs
