// Smoothing a fleet of logs (solver/smooth_many.h, fgs_smooth --logs):
// outputs that do not depend on the thread count, byte for byte, and equal
// to fgs_smooth on each log alone; a failing log named in its table line
// while the others are written; clashing output names and outputs that
// would overwrite an input rejected before anything is written; the flags'
// exclusions.

#include "solver/smooth_many.h"

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "problems/log.h"
#include "problems/path_list.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using testing::BinaryDir;
using testing::FileExists;
using testing::MakeTempDir;
using testing::ReadText;
using testing::RunProgram;
using testing::SourceDir;
using testing::WriteText;

std::string ExampleSetup(const std::string& name) {
  return SourceDir() + "/data/" + name + "/setup.yaml";
}

Setup Load(const std::string& path) {
  Setup setup;
  const Status s = LoadSetup(path, &setup);
  EXPECT_TRUE(s.ok()) << s.message();
  return setup;
}

// n logs of the setup, seeds 1..n, as dir/run<seed>.csv.
std::vector<std::string> SimulateLogs(const Setup& setup, int n,
                                      double duration, const std::string& dir) {
  std::vector<std::string> paths;
  for (int seed = 1; seed <= n; ++seed) {
    Simulation sim;
    EXPECT_TRUE(Simulate(setup, duration, seed, &sim).ok());
    paths.push_back(dir + "/run" + std::to_string(seed) + ".csv");
    EXPECT_TRUE(WriteLog(paths.back(), setup, sim.rows).ok());
  }
  return paths;
}

PathList ListOf(const std::vector<std::string>& paths) {
  std::string value;
  for (const std::string& p : paths) value += (value.empty() ? "" : ",") + p;
  PathList list;
  const Status s = ExpandPathList("logs", value, &list);
  EXPECT_TRUE(s.ok()) << s.message();
  return list;
}

std::vector<std::string> Files(const std::string& dir) {
  std::vector<std::string> names;
  if (!std::filesystem::is_directory(dir)) return names;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    names.push_back(e.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

int Lines(const std::string& text) {
  return static_cast<int>(std::count(text.begin(), text.end(), '\n'));
}

class ThreadCount : public ::testing::TestWithParam<std::string> {};

// One thread or three: the same files, byte for byte (a cv setup with a
// constant bias, and a ct one with a random-walk gyro bias).
TEST_P(ThreadCount, DoesNotChangeTheOutputs) {
  const std::string dir = MakeTempDir();
  const fgs::Setup setup = Load(ExampleSetup(GetParam()));
  const PathList logs = ListOf(SimulateLogs(setup, 5, 30.0, dir));
  std::vector<std::vector<LogSmoothing>> runs;
  for (int threads : {1, 3}) {
    SmoothManyOptions options;
    options.num_threads = threads;
    options.out_dir = dir + "/out" + std::to_string(threads);
    options.write_biases = true;
    std::vector<LogSmoothing> results;
    const Status s = SmoothMany(setup, logs, options, &results);
    ASSERT_TRUE(s.ok()) << s.message();
    ASSERT_EQ(results.size(), 5u);
    for (size_t i = 0; i < results.size(); ++i) {
      EXPECT_TRUE(results[i].status.ok()) << results[i].status.message();
      EXPECT_TRUE(results[i].written);
      EXPECT_EQ(results[i].log, logs.paths[i]);  // list order
      EXPECT_GT(results[i].rows, 0);
      EXPECT_TRUE(results[i].converged);
    }
    runs.push_back(results);
  }
  const std::vector<std::string> names = Files(dir + "/out1");
  ASSERT_EQ(names.size(), 10u);
  EXPECT_EQ(Files(dir + "/out3"), names);
  for (const std::string& name : names) {
    SCOPED_TRACE(name);
    const std::string a = ReadText(dir + "/out1/" + name);
    EXPECT_FALSE(a.empty());
    EXPECT_TRUE(a == ReadText(dir + "/out3/" + name));
  }
  for (size_t i = 0; i < runs[0].size(); ++i) {
    EXPECT_EQ(runs[0][i].iterations, runs[1][i].iterations);
    EXPECT_EQ(runs[0][i].final_cost, runs[1][i].final_cost);
  }
}

INSTANTIATE_TEST_SUITE_P(Setups, ThreadCount,
                         ::testing::Values("radar", "turn"));

TEST(FgsSmoothLogs, ThreadsOneAndTwoWriteTheSameFilesAsEachLogAlone) {
  const std::string dir = MakeTempDir();
  const std::string setup_path = ExampleSetup("radar");
  const std::vector<std::string> paths =
      SimulateLogs(Load(setup_path), 4, 30.0, dir);
  std::string list = "# the fleet\n";
  for (const std::string& p : paths) {
    list += std::filesystem::path(p).filename().string() + "\n";
  }
  WriteText(dir + "/fleet.txt", list);
  for (const char* threads : {"1", "2"}) {
    const auto r = RunProgram(
        "fgs_smooth", "--setup=" + setup_path + " --logs=@" + dir +
                          "/fleet.txt --out_dir=" + dir + "/out" + threads +
                          " --write_biases --quiet --threads=" + threads);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(r.err.empty()) << r.err;
    // A header, a line per log in list order, the total.
    EXPECT_EQ(Lines(r.out), 6) << r.out;
    EXPECT_EQ(r.out.rfind("log ", 0), 0u) << r.out;
    size_t at = 0;
    for (const std::string& p : paths) {
      const size_t line = r.out.find("\n" + p + " ", at);
      ASSERT_NE(line, std::string::npos) << p << " in\n" << r.out;
      EXPECT_NE(r.out.find(" yes ", line), std::string::npos);
      at = line + 1;
    }
    EXPECT_NE(r.out.find("smoothed 4 logs (4 written, 0 failed) on " +
                         std::string(threads) + " thread(s)"),
              std::string::npos)
        << r.out;
  }
  ASSERT_EQ(Files(dir + "/out1").size(), 8u);
  EXPECT_EQ(Files(dir + "/out2"), Files(dir + "/out1"));
  for (const std::string& name : Files(dir + "/out1")) {
    EXPECT_TRUE(ReadText(dir + "/out1/" + name) ==
                ReadText(dir + "/out2/" + name))
        << name;
  }
  // Each the same as fgs_smooth --log on that log alone.
  for (int k = 1; k <= 4; ++k) {
    const std::string run = "run" + std::to_string(k);
    const auto r =
        RunProgram("fgs_smooth", "--setup=" + setup_path + " --log=" + dir +
                                     "/" + run + ".csv --out=" + dir +
                                     "/single.csv --biases_out=" + dir +
                                     "/single_biases.csv --quiet");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(ReadText(dir + "/single.csv") ==
                ReadText(dir + "/out2/" + run + ".csv"))
        << run;
    EXPECT_TRUE(ReadText(dir + "/single_biases.csv") ==
                ReadText(dir + "/out2/" + run + ".biases.csv"))
        << run;
  }
}

TEST(FgsSmoothLogs, FailingLogIsNamedAndTheOthersAreWritten) {
  const std::string dir = MakeTempDir();
  const std::string setup_path = ExampleSetup("radar");
  std::vector<std::string> paths = SimulateLogs(Load(setup_path), 3, 20.0, dir);
  // run2's fourth line becomes a bad row; an earlier output of run2 stays.
  std::string text = ReadText(paths[1]);
  size_t p = 0;
  for (int k = 0; k < 3; ++k) p = text.find('\n', p) + 1;
  text.replace(p, text.find('\n', p) - p, "2,radar,1x,2");
  WriteText(paths[1], text);
  const std::string out = dir + "/out";
  std::filesystem::create_directory(out);
  WriteText(out + "/run2.csv", "an earlier run2.csv\n");
  const auto r = RunProgram(
      "fgs_smooth", "--setup=" + setup_path + " --logs=" + paths[0] + "," +
                        paths[1] + "," + paths[2] + " --out_dir=" + out +
                        " --quiet --threads=2");
  EXPECT_EQ(r.exit_code, 1) << r.err;
  // The table line of run2 carries its error.
  const size_t line = r.out.find("\n" + paths[1] + " ");
  ASSERT_NE(line, std::string::npos) << r.out;
  const std::string table_line =
      r.out.substr(line + 1, r.out.find('\n', line + 1) - line - 1);
  EXPECT_NE(table_line.find("FAILED: " + paths[1] +
                            ":4: value y1 '1x' is not a finite number"),
            std::string::npos)
      << table_line;
  EXPECT_NE(r.out.find("smoothed 3 logs (2 written, 1 failed)"),
            std::string::npos)
      << r.out;
  // One line on stderr, naming it.
  EXPECT_EQ(Lines(r.err), 1) << r.err;
  EXPECT_EQ(
      r.err.rfind("fgs_smooth: error: 1 of 3 logs failed (" + paths[1], 0), 0u)
      << r.err;
  EXPECT_EQ(Files(out),
            (std::vector<std::string>{"run1.csv", "run2.csv", "run3.csv"}));
  EXPECT_EQ(ReadText(out + "/run2.csv"), "an earlier run2.csv\n");
  EXPECT_NE(ReadText(out + "/run1.csv").rfind("t,x1,", 0), std::string::npos);
}

TEST(SmoothMany, UnconvergedLogFailsUnlessAllowed) {
  const std::string dir = MakeTempDir();
  const fgs::Setup setup = Load(ExampleSetup("radar"));
  const PathList logs = ListOf(SimulateLogs(setup, 2, 20.0, dir));
  SmoothManyOptions options;
  options.smoother.max_iterations = 1;
  options.out_dir = dir + "/out";
  options.num_threads = 2;
  std::vector<LogSmoothing> results;
  ASSERT_TRUE(SmoothMany(setup, logs, options, &results).ok());
  EXPECT_EQ(CountFailed(results), 2);
  for (const LogSmoothing& r : results) {
    EXPECT_TRUE(r.solved);
    EXPECT_FALSE(r.converged);
    EXPECT_GT(r.iterations, 0);
    EXPECT_NE(r.status.message().find("--allow_unconverged"),
              std::string::npos);
    EXPECT_FALSE(r.written);
  }
  EXPECT_TRUE(Files(options.out_dir).empty());
  const std::vector<std::string> table = SummaryTable(results);
  ASSERT_EQ(table.size(), 3u);
  EXPECT_NE(table[1].find("  no  "), std::string::npos) << table[1];
  EXPECT_NE(table[1].find("FAILED: " + logs.paths[0] + ": the solver"),
            std::string::npos)
      << table[1];
  options.smoother.allow_unconverged = true;
  ASSERT_TRUE(SmoothMany(setup, logs, options, &results).ok());
  EXPECT_EQ(CountFailed(results), 0);
  EXPECT_EQ(Files(options.out_dir).size(), 2u);
  EXPECT_NE(results[0].warnings.at(0).find("unconverged"), std::string::npos);
}

TEST(SmoothMany, SummaryTableHasAColumnPerFieldAndDashesWhereUnknown) {
  std::vector<LogSmoothing> results(2);
  results[0].log = "a/long_name.csv";
  results[0].rows = 900;
  results[0].states = 601;
  results[0].iterations = 8;
  results[0].solved = true;
  results[0].converged = true;
  results[0].final_cost = 966.901;
  results[0].seconds = 0.4123;
  results[1].log = "b.csv";
  results[1].status = Status::AtLine("b.csv", 3, "bad row");
  results[1].seconds = 0.001;
  const std::vector<std::string> table = SummaryTable(results);
  ASSERT_EQ(table.size(), 3u);
  EXPECT_EQ(table[0],
            "log              rows  states  iterations  converged  final_cost "
            " seconds");
  EXPECT_EQ(table[1],
            "a/long_name.csv   900     601           8  yes           966.901 "
            "   0.412");
  EXPECT_EQ(table[2],
            "b.csv               -       -           -  -                   - "
            "   0.001  FAILED: b.csv:3: bad row");
}

TEST(SmoothMany, SameStemIsAnErrorBeforeAnythingIsWritten) {
  const std::string dir = MakeTempDir();
  const fgs::Setup setup = Load(ExampleSetup("radar"));
  std::vector<std::string> paths = SimulateLogs(setup, 1, 10.0, dir);
  std::filesystem::create_directory(dir + "/b");
  std::filesystem::copy_file(paths[0], dir + "/b/run1.csv");
  WriteText(dir + "/list.txt", "run1.csv\n# the copy\nb/run1.csv\n");
  PathList logs;
  ASSERT_TRUE(ExpandPathList("logs", "@" + dir + "/list.txt", &logs).ok());
  SmoothManyOptions options;
  options.out_dir = dir + "/out";
  std::vector<LogSmoothing> results;
  Status s = SmoothMany(setup, logs, options, &results);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), "--logs: '" + dir + "/run1.csv' (" + dir +
                             "/list.txt:1) and '" + dir + "/b/run1.csv' (" +
                             dir + "/list.txt:3) would both write " + dir +
                             "/out/run1.csv (outputs are named by the log's "
                             "stem): rename one, or smooth them into "
                             "different --out_dir folders");
  EXPECT_FALSE(FileExists(options.out_dir));
  EXPECT_TRUE(results.empty());
  // A stem that is another's biases file: only with write_biases.
  std::filesystem::copy_file(paths[0], dir + "/run1.biases.csv");
  logs = ListOf({paths[0], dir + "/run1.biases.csv"});
  ASSERT_TRUE(SmoothMany(setup, logs, options, &results).ok());
  options.out_dir = dir + "/out2";
  options.write_biases = true;
  s = SmoothMany(setup, logs, options, &results);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(
      s.message().find("would both write " + dir + "/out2/run1.biases.csv"),
      std::string::npos)
      << s.message();
  EXPECT_FALSE(FileExists(options.out_dir));
}

TEST(FgsSmoothLogs, SameStemIsAOneLineErrorAndNothingIsWritten) {
  const std::string dir = MakeTempDir();
  const std::string setup_path = ExampleSetup("radar");
  std::vector<std::string> paths = SimulateLogs(Load(setup_path), 1, 10.0, dir);
  std::filesystem::create_directory(dir + "/b");
  std::filesystem::copy_file(paths[0], dir + "/b/run1.csv");
  const auto r = RunProgram(
      "fgs_smooth", "--setup=" + setup_path + " --logs=" + paths[0] + "," +
                        dir + "/b/run1.csv --out_dir=" + dir + "/out");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(Lines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("would both write " + dir + "/out/run1.csv"),
            std::string::npos)
      << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_FALSE(FileExists(dir + "/out"));
}

TEST(SmoothMany, OutputThatWouldReplaceAnInputIsAnError) {
  const std::string dir = MakeTempDir();
  const fgs::Setup setup = Load(ExampleSetup("radar"));
  const PathList logs = ListOf(SimulateLogs(setup, 2, 10.0, dir));
  const std::string before = ReadText(logs.paths[0]);
  SmoothManyOptions options;
  options.out_dir = dir;  // the logs' own folder
  std::vector<LogSmoothing> results;
  Status s = SmoothMany(setup, logs, options, &results);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("is the log '" + logs.paths[0] +
                             "' (--logs item 1): it would be overwritten"),
            std::string::npos)
      << s.message();
  EXPECT_EQ(ReadText(logs.paths[0]), before);
  // The setup, given as another input.
  WriteText(dir + "/setup.yaml", "state: cv\n");
  WriteText(dir + "/setup.csv", "t,sensor,y1,y2\n");
  options.out_dir = dir;
  options.other_inputs = {dir + "/setup.csv"};
  s = SmoothMany(setup, ListOf({dir + "/setup.yaml"}), options, &results);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("is '" + dir + "/setup.csv'"), std::string::npos)
      << s.message();
}

TEST(SmoothMany, OutputFolderIsCreatedButItsParentMustExist) {
  const std::string dir = MakeTempDir();
  const fgs::Setup setup = Load(ExampleSetup("radar"));
  const PathList logs = ListOf(SimulateLogs(setup, 1, 10.0, dir));
  SmoothManyOptions options;
  options.out_dir = dir + "/no/such";
  std::vector<LogSmoothing> results;
  Status s = SmoothMany(setup, logs, options, &results);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("does not exist"), std::string::npos)
      << s.message();
  options.out_dir = logs.paths[0];  // a file
  s = SmoothMany(setup, logs, options, &results);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("--out_dir is not a folder"), std::string::npos)
      << s.message();
  options.out_dir = dir + "/new";
  s = SmoothMany(setup, logs, options, &results);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(Files(options.out_dir), (std::vector<std::string>{"run1.csv"}));
  options.num_threads = 0;
  EXPECT_FALSE(SmoothMany(setup, logs, options, &results).ok());
}

TEST(FgsSmoothLogs, FlagsThatDoNotGoTogetherAreOneLineErrors) {
  const std::string dir = MakeTempDir();
  const std::string setup_path = ExampleSetup("radar");
  const std::string log = SimulateLogs(Load(setup_path), 1, 10.0, dir).front();
  const std::string base = "--setup=" + setup_path + " ";
  struct Case {
    std::string args, expected;
  };
  const std::vector<Case> cases = {
      {"--log=" + log + " --logs=" + log + " --out_dir=" + dir + "/o",
       "--log and --logs are mutually exclusive"},
      {"--logs=" + log + " --out=" + dir + "/o.csv --out_dir=" + dir + "/o",
       "--out and --out_dir are mutually exclusive"},
      {"--logs=" + log + " --out=" + dir + "/o.csv", "--out is one file"},
      {"--logs=" + log, "--out_dir is required"},
      {"--log=" + log + " --out_dir=" + dir + "/o",
       "--out_dir goes with --logs"},
      {"--log=" + log + " --out=" + dir + "/o.csv --write_biases",
       "--write_biases goes with --logs"},
      {"--logs=" + log + " --out_dir=" + dir + "/o --biases_out=" + dir +
           "/b.csv",
       "--biases_out is one file"},
      {"--logs=" + log + " --out_dir=" + dir + "/o --initial_guess=" + log,
       "--initial_guess=FILE is one log's start"},
      {"--logs=" + log + " --out_dir=" + dir + "/o --threads=0",
       "--threads must be in 1..64"},
      {"--logs=@" + dir + "/none.txt --out_dir=" + dir + "/o",
       dir + "/none.txt: cannot open the list file of --logs"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.args);
    const auto r = RunProgram("fgs_smooth", base + c.args);
    EXPECT_EQ(r.exit_code, 1);
    EXPECT_EQ(Lines(r.err), 1) << r.err;
    EXPECT_EQ(r.err.rfind("fgs_smooth: error: " + c.expected, 0), 0u) << r.err;
  }
  EXPECT_EQ(Files(dir), (std::vector<std::string>{"run1.csv"}));
}

}  // namespace
}  // namespace fgs
