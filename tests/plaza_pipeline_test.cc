// The Plaza2 pipeline (tools/plaza_pipeline.sh, docs/plaza2.md) on real
// data: data/plaza2 (a copy of the public Plaza2 data), cut to its first
// 120 s to keep the test short (the converter takes any folder of that
// shape). Converts, calibrates with the truth, smooths with and without the
// calibration, and checks that the calibration lowers the position error,
// and what it found.

#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "gtest/gtest.h"
#include "problems/setup.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using testing::MakeTempDir;
using testing::ReadText;
using testing::WriteText;

// Copies the CSV's header and the rows whose first field is at most t_max.
void CropCsv(const std::string& from, const std::string& to, double t_max) {
  std::ifstream in(from);
  ASSERT_TRUE(in.good()) << from;
  std::string line, out;
  bool header = true;
  while (std::getline(in, line)) {
    if (header || std::stod(line.substr(0, line.find(','))) <= t_max)
      out += line + "\n";
    header = false;
  }
  WriteText(to, out);
}

double FirstTime(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header
  std::getline(in, line);
  return std::stod(line.substr(0, line.find(',')));
}

TEST(PlazaPipeline, CalibrationLowersThePositionError) {
  const std::string data = testing::SourceDir() + "/data/plaza2";
  const std::string dir = MakeTempDir();
  const std::string in = dir + "/plaza2_120s";
  const std::string work = dir + "/work";
  ASSERT_EQ(std::system(("mkdir -p " + in).c_str()), 0);
  // The first 120 s: the 21 s standstill at the start and about 400 m of
  // driving. Ranges only up to the truth's last time, which must cover them.
  const double t_end = FirstTime(data + "/ground_truth.csv") + 120.0;
  CropCsv(data + "/ground_truth.csv", in + "/ground_truth.csv", t_end);
  CropCsv(data + "/odometry.csv", in + "/odometry.csv", t_end);
  CropCsv(data + "/ranges.csv", in + "/ranges.csv", t_end - 0.1);
  WriteText(in + "/beacons.csv", ReadText(data + "/beacons.csv"));

  const std::string cmd = "FGS_PIPELINE_QUICK=1 " + testing::SourceDir() +
                          "/tools/plaza_pipeline.sh " + in + " " + work + " " +
                          testing::BinaryDir() + " >" + dir + "/out.txt 2>&1";
  const int status = std::system(cmd.c_str());
  const std::string out = ReadText(dir + "/out.txt");
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << out;
  std::map<std::string, double> rmse;
  std::istringstream lines(out);
  std::string line;
  while (std::getline(lines, line)) {
    std::istringstream f(line);
    std::string tag, name;
    double value;
    if (f >> tag >> name >> value && tag == "rmse") rmse[name] = value;
  }
  ASSERT_EQ(rmse.count("uncalibrated"), 1u) << out;
  ASSERT_EQ(rmse.count("calibrated"), 1u) << out;
  ASSERT_EQ(rmse.count("dead_reckoning"), 1u) << out;
  std::printf("%s", out.c_str());
  EXPECT_LT(rmse["calibrated"], rmse["uncalibrated"]) << out;
  EXPECT_LT(rmse["calibrated"], rmse["dead_reckoning"]) << out;

  // What the calibration found: the ranges read about 6.9 % long, for every
  // beacon (the converter's direct fit against the truth, docs/plaza2.md).
  fgs::Setup calibrated;
  const Status s = LoadSetup(work + "/calibrated.yaml", &calibrated);
  ASSERT_TRUE(s.ok()) << s.message();
  int beacons = 0;
  for (const SensorSpec& sensor : calibrated.sensors) {
    if (sensor.name.rfind("beacon_", 0) != 0) continue;
    ++beacons;
    ASSERT_TRUE(sensor.scale.has_value && sensor.scale.cov_given)
        << sensor.name;
    const double std = std::sqrt(sensor.scale.prior_cov(0, 0));
    EXPECT_NEAR(sensor.scale.value[0], 0.069, 4.0 * std + 0.002) << sensor.name;
  }
  EXPECT_EQ(beacons, 4);
  if (!HasFailure()) std::system(("rm -rf " + dir).c_str());
}

// docs/plaza2.md quotes the pipeline's generated tables (results.md,
// calibration.md) between its markers: the full pipeline on the bundled
// plaza2 must print them as quoted, the words exactly and the numbers to
// 1e-3, so the docs cannot go stale.
std::string Quoted(const std::string& doc, const std::string& name) {
  const std::string begin = "<!-- plaza_pipeline " + name + ": begin -->\n";
  const std::string end = "<!-- plaza_pipeline " + name + ": end -->";
  const std::size_t i = doc.find(begin), j = doc.find(end);
  if (i == std::string::npos || j == std::string::npos || j < i) return "";
  return doc.substr(i + begin.size(), j - i - begin.size());
}

TEST(PlazaPipeline, DocsQuoteTheTablesTheFullPipelineWrites) {
#ifdef FGS_SANITIZED
  GTEST_SKIP() << "an -O1 build may take other iteration counts";
#endif
  const std::string work = testing::MakeTempDir();
  const testing::RunResult run =
      testing::RunShell(testing::SourceDir() + "/tools/plaza_pipeline.sh " +
                        testing::SourceDir() + "/data/plaza2 " + work + " " +
                        testing::BinaryDir());
  ASSERT_EQ(run.exit_code, 0) << run.out << run.err;
  const std::string doc =
      testing::ReadText(testing::SourceDir() + "/docs/plaza2.md");
  for (const std::string name : {"results", "calibration"}) {
    SCOPED_TRACE(name +
                 " (refresh: FGS_PIPELINE_DOCS=docs/plaza2.md "
                 "tools/plaza_pipeline.sh)");
    std::istringstream quoted(Quoted(doc, name));
    std::istringstream made(testing::ReadText(work + "/" + name + ".md"));
    std::string q, m;
    int lines = 0;
    while (std::getline(made, m)) {
      ++lines;
      ASSERT_TRUE(static_cast<bool>(std::getline(quoted, q)))
          << "docs/plaza2.md lacks the line: " << m;
      EXPECT_TRUE(testing::SameWordsAndNumbers(q, m, 1e-3))
          << "docs/plaza2.md: " << q << "\npipeline: " << m;
    }
    EXPECT_FALSE(static_cast<bool>(std::getline(quoted, q)))
        << "docs/plaza2.md has a line the pipeline no longer writes: " << q;
    EXPECT_GE(lines, 4);
  }
  if (!HasFailure()) testing::RunShell("rm -rf " + work);
}

}  // namespace
}  // namespace fgs
