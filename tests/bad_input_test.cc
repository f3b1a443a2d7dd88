// Bad input, end to end. Each case runs one of the programs on one faulty
// file or flag and checks the contract of the project's DESIGN.md:
//   - a non-zero exit (and no crash: no signal);
//   - exactly one line on stderr, naming the file and, where a line applies,
//     the line ("path:LINE: ..."; "path: ..." for a fault of the whole
//     file), and a word of the fault;
//   - no output: a missing output file is not created, an existing one is
//     left as it was, and no temporary file is left behind.
// Every case runs twice, without and with earlier output files.
// docs/errors.md catalogues the classes of bad input and their messages.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "problems/trajectory.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using testing::FileExists;
using testing::ReadText;
using testing::RunProgram;
using testing::WriteText;

// The valid files every case starts from; a case replaces one of them.
// kSetup's lines: 1 state, 2 motion, 3 prior, 4 t, 5 mean, 6 std, 7 sensors,
// 8 gnss, 9 type, 10 R.
constexpr char kSetup[] =
    "state: cv\n"
    "motion: {q: 0.5}\n"
    "prior:\n"
    "  t: 0.0\n"
    "  mean: [0, 0, 5, 2]\n"
    "  std: [2, 2, 1, 1]\n"
    "sensors:\n"
    "  gnss:\n"
    "    type: gnss_position\n"
    "    R: [[4.0, 0.5], [0.5, 3.0]]\n";
// Lines: 1 header, 2..4 rows at t = 1, 2, 3.
constexpr char kLog[] =
    "t,sensor,y1,y2\n"
    "1,gnss,5.1,2.2\n"
    "2,gnss,10.3,3.9\n"
    "3,gnss,15.2,6.1\n";
// What fgs_calibrate needs: a constant bias without a value.
const std::string kCalibrationSetup =
    std::string(kSetup) + "    bias: {model: constant, prior_std: [5, 5]}\n";
constexpr char kTruth[] =
    "t,x1,x2,x3,x4\n"
    "1,5,2,5,2\n"
    "2,10,4,5,2\n"
    "3,15,6,5,2\n";
constexpr char kEstimatesHeader[] =
    "t,x1,x2,x3,x4,P11,P12,P13,P14,P22,P23,P24,P33,P34,P44\n";
constexpr char kIdentityCov[] = "1,0,0,0,1,0,0,1,0,1";

std::string Estimates(const std::string& row2_cov = kIdentityCov) {
  return std::string(kEstimatesHeader) + "1,5,2,5,2," + kIdentityCov +
         "\n2,10,4,5,2," + row2_cov + "\n3,15,6,5,2," + kIdentityCov + "\n";
}

// The file's text with line `line` (1-based) replaced by `text` (which may
// hold several lines, or be empty to delete the line).
std::string ReplaceLine(const std::string& file, int line,
                        const std::string& text) {
  std::vector<std::string> lines;
  size_t start = 0;
  while (start < file.size()) {
    const size_t end = file.find('\n', start);
    lines.push_back(file.substr(start, end - start));
    start = end + 1;
  }
  std::string out;
  for (int i = 0; i < static_cast<int>(lines.size()); ++i) {
    if (i + 1 != line) {
      out += lines[i] + "\n";
    } else if (!text.empty()) {
      out += text + "\n";
    }
  }
  return out;
}

// Bytes 0..255, four times: what a binary file looks like.
std::string Binary() {
  std::string bytes;
  for (int k = 0; k < 1024; ++k) bytes.push_back(static_cast<char>(k % 256));
  return bytes;
}

// A file content that makes the case create a directory instead.
const char kDirectory[] = "<a directory>";

struct BadInput {
  std::string name;
  std::string program;
  std::map<std::string, std::string> files;  // replaces the defaults
  std::string args;                          // "{dir}" is the case's folder
  std::string file;   // the file the message names ("" for a flag)
  int line = 0;       // the line it names, 0 for a fault of the whole file
  std::string fault;  // a word of the fault
  std::vector<std::string> outputs;  // what the program would write

  // For the test names.
  friend std::ostream& operator<<(std::ostream& os, const BadInput& c) {
    return os << c.name;
  }
};

const char kSmoothArgs[] =
    "--setup={dir}/setup.yaml --log={dir}/log.csv --out={dir}/out.csv "
    "--biases_out={dir}/biases.csv";
const char kSimulateArgs[] =
    "--setup={dir}/setup.yaml --duration=10 --seed=3 --log={dir}/sim_log.csv "
    "--truth={dir}/sim_truth.csv";
const char kEvaluateArgs[] =
    "--estimates={dir}/est.csv --truth={dir}/truth.csv";

BadInput Smooth(std::string name, std::map<std::string, std::string> files,
                std::string file, int line, std::string fault,
                std::string extra_args = "") {
  return {std::move(name),  "fgs_smooth",
          std::move(files), std::string(kSmoothArgs) + extra_args,
          std::move(file),  line,
          std::move(fault), {"out.csv", "biases.csv"}};
}

BadInput SetupCase(std::string name, std::string yaml, int line,
                   std::string fault) {
  return Smooth(std::move(name), {{"setup.yaml", std::move(yaml)}},
                "setup.yaml", line, std::move(fault));
}

BadInput LogCase(std::string name, std::string log, int line,
                 std::string fault) {
  return Smooth(std::move(name), {{"log.csv", std::move(log)}}, "log.csv", line,
                std::move(fault));
}

BadInput EvaluateCase(std::string name, std::string file, std::string text,
                      int line, std::string fault) {
  return {std::move(name),
          "fgs_evaluate",
          {{file, std::move(text)}},
          kEvaluateArgs,
          file,
          line,
          std::move(fault),
          {}};
}

BadInput TruthCase(std::string name, std::string truth, int line,
                   std::string fault) {
  return EvaluateCase(std::move(name), "truth.csv", std::move(truth), line,
                      std::move(fault));
}

BadInput FlagCase(std::string name, std::string program, std::string args,
                  std::string fault, std::vector<std::string> outputs) {
  return {std::move(name),  std::move(program), {}, std::move(args), "", 0,
          std::move(fault), std::move(outputs)};
}

std::vector<BadInput> Cases() {
  const std::string s = kSetup;
  const std::string l = kLog;
  std::vector<BadInput> c;

  // The setup (YAML).
  c.push_back(SetupCase("SetupBrokenYaml", ReplaceLine(s, 2, "motion: {q: 0.5"),
                        3, "invalid YAML"));
  c.push_back(SetupCase("SetupTabIndent",
                        ReplaceLine(s, 9, "\ttype: gnss_position"), 9,
                        "invalid YAML"));
  c.push_back(SetupCase("SetupDeeplyNested",
                        "state: " + std::string(20000, '[') + "\n", 0,
                        "nested more than"));
  c.push_back(SetupCase("SetupEmpty", "", 0, "empty"));
  c.push_back(SetupCase("SetupCommentsOnly", "# state: cv\n", 0, "empty"));
  c.push_back(
      SetupCase("SetupNotAMap", "- state\n- cv\n", 1, "must be a YAML map"));
  c.push_back(SetupCase("SetupStringForNumber",
                        ReplaceLine(s, 2, "motion: {q: fast}"), 2,
                        "'fast' is not a number"));
  c.push_back(SetupCase("SetupMalformedNumber",
                        ReplaceLine(s, 5, "  mean: [0, 0, 5.0.1, 2]"), 5,
                        "'5.0.1' is not a number"));
  c.push_back(SetupCase("SetupEmptyNumber", ReplaceLine(s, 2, "motion: {q: }"),
                        2, "must be a number"));
  c.push_back(SetupCase("SetupNanNumber",
                        ReplaceLine(s, 2, "motion: {q: .nan}"), 2,
                        "is not finite"));
  c.push_back(SetupCase("SetupInfNumber",
                        ReplaceLine(s, 5, "  mean: [0, 0, .inf, 2]"), 5,
                        "is not finite"));
  c.push_back(SetupCase("SetupOverflowingNumber",
                        ReplaceLine(s, 5, "  mean: [0, 0, 1e999, 2]"), 5,
                        "is not finite"));
  c.push_back(SetupCase("SetupNanPriorTime", ReplaceLine(s, 4, "  t: nan"), 4,
                        "is not finite"));
  c.push_back(SetupCase("SetupMissingKey", ReplaceLine(s, 2, ""), 1,
                        "missing key 'motion'"));
  c.push_back(SetupCase("SetupMissingNoise", ReplaceLine(s, 10, ""), 9,
                        "missing noise"));
  c.push_back(SetupCase("SetupUnknownKey",
                        ReplaceLine(s, 2, "motoin: {q: 0.5}"), 2,
                        "unknown key 'motoin'"));
  c.push_back(SetupCase("SetupDuplicateKey",
                        ReplaceLine(s, 1, "state: cv\nstate: ct"), 2,
                        "appears twice"));
  c.push_back(
      SetupCase("SetupDuplicateSensor",
                s + "  gnss:\n    type: gnss_position\n    std: [1, 1]\n", 11,
                "defined twice"));
  // Once a failed round trip through SetupToYaml (found by the fuzzer).
  c.push_back(SetupCase("SetupSensorNameNotAscii",
                        ReplaceLine(s, 8, "  gnss\xff\x7f:"), 8,
                        "must be non-empty printable ASCII"));
  c.push_back(SetupCase("SetupUnknownState", ReplaceLine(s, 1, "state: ca"), 1,
                        "state must be one of cv, ct, not 'ca'"));
  c.push_back(SetupCase("SetupUnknownSensorType",
                        ReplaceLine(s, 9, "    type: lidar"), 9,
                        "unknown sensor type 'lidar'"));
  c.push_back(SetupCase("SetupYawRateWithCv",
                        ReplaceLine(ReplaceLine(s, 10, "    std: [0.01]"), 9,
                                    "    type: yaw_rate"),
                        9,
                        "type yaw_rate reads the heading or turn rate, which "
                        "a cv state does not have"));
  c.push_back(SetupCase("SetupNonSpdR",
                        ReplaceLine(s, 10, "    R: [[1, 2], [2, 1]]"), 10,
                        "not symmetric positive definite"));
  c.push_back(SetupCase("SetupAsymmetricR",
                        ReplaceLine(s, 10, "    R: [[1, 0.5], [0, 1]]"), 10,
                        "not symmetric positive definite"));
  c.push_back(SetupCase("SetupWrongSizeR", ReplaceLine(s, 10, "    R: [[1]]"),
                        10, "2x2"));
  c.push_back(SetupCase(
      "SetupWrongSizeCov",
      ReplaceLine(s, 6, "  cov: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]"), 6, "4x4"));
  c.push_back(SetupCase("SetupRaggedCov",
                        ReplaceLine(s, 6,
                                    "  cov: [[1, 0, 0, 0], [0, 1, 0], [0, 0, "
                                    "1, 0], [0, 0, 0, 1]]"),
                        6, "row 2 must have 4 values"));
  c.push_back(SetupCase("SetupWrongLengthMean",
                        ReplaceLine(s, 5, "  mean: [0, 0, 5]"), 5,
                        "must have 4 values, has 3"));
  c.push_back(SetupCase("SetupNegativeStd",
                        ReplaceLine(s, 6, "  std: [2, -2, 1, 1]"), 6,
                        "std must be positive"));
  c.push_back(SetupCase("SetupNegativeQ",
                        ReplaceLine(s, 2, "motion: {q: -0.5}"), 2,
                        "q must be positive"));
  c.push_back(SetupCase("SetupZeroQ", ReplaceLine(s, 2, "motion: {q: 0}"), 2,
                        "q must be positive"));
  c.push_back(SetupCase("SetupNegativeBiasQ",
                        s + "    bias: {model: random_walk, q: -1}\n", 11,
                        "bias q must be positive"));
  // Once a crash: 1e200^2 overflows to inf, and the factor's CHECK fired.
  c.push_back(SetupCase("SetupStdOverflows",
                        ReplaceLine(s, 10, "    std: [1e200, 1]"), 10,
                        "must lie in"));
  c.push_back(SetupCase("SetupBinary", Binary(), 0, "not a text file"));
  c.push_back(Smooth("SetupMissingFile", {}, "missing.yaml", 0, "cannot open",
                     " --setup={dir}/missing.yaml"));
  c.push_back(SetupCase("SetupIsADirectory", kDirectory, 0, "directory"));

  // The log (CSV).
  c.push_back(LogCase("LogMalformedNumber",
                      ReplaceLine(l, 3, "2,gnss,10.3x,3.9"), 3,
                      "'10.3x' is not a finite number"));
  c.push_back(LogCase("LogEmptyNumber", ReplaceLine(l, 3, "2,gnss,,3.9"), 3,
                      "'' is not a finite number"));
  c.push_back(LogCase("LogNanNumber", ReplaceLine(l, 3, "2,gnss,nan,3.9"), 3,
                      "'nan' is not a finite number"));
  c.push_back(LogCase("LogInfNumber", ReplaceLine(l, 3, "2,gnss,10.3,inf"), 3,
                      "'inf' is not a finite number"));
  c.push_back(LogCase("LogOverflowingNumber",
                      ReplaceLine(l, 3, "2,gnss,1e999,3.9"), 3,
                      "'1e999' is not a finite number"));
  c.push_back(LogCase("LogHexNumber", ReplaceLine(l, 3, "2,gnss,0x1p3,3.9"), 3,
                      "'0x1p3' is not a finite number"));
  c.push_back(LogCase("LogNanTime", ReplaceLine(l, 3, "nan,gnss,10.3,3.9"), 3,
                      "time 'nan' is not a finite number"));
  c.push_back(LogCase("LogInfTime", ReplaceLine(l, 4, "-inf,gnss,15.2,6.1"), 4,
                      "time '-inf' is not a finite number"));
  c.push_back(LogCase("LogTimeInNanoseconds",
                      ReplaceLine(l, 4, "1700000000000000000,gnss,15.2,6.1"), 4,
                      "beyond"));
  c.push_back(LogCase("LogTooFewValues", ReplaceLine(l, 3, "2,gnss,10.3"), 3,
                      "takes 2 value(s), the row has 1"));
  c.push_back(LogCase("LogTooManyValues",
                      ReplaceLine(l, 3, "2,gnss,10.3,3.9,0"), 3,
                      "takes 2 value(s), the row has 3"));
  c.push_back(LogCase("LogNoValues", ReplaceLine(l, 3, "2,gnss"), 3,
                      "expected t,sensor,y1"));
  c.push_back(LogCase("LogUnknownSensor", ReplaceLine(l, 3, "2,radar,10.3,3.9"),
                      3, "unknown sensor 'radar'"));
  c.push_back(LogCase("LogBadHeader", ReplaceLine(l, 1, "t,sensors,y1,y2"), 1,
                      "header must begin"));
  c.push_back(LogCase("LogHeaderOnly", "t,sensor,y1,y2\n", 0, "no rows"));
  c.push_back(LogCase("LogEmpty", "", 0, "no rows"));
  c.push_back(LogCase("LogBinary", Binary(), 1, "not a text file"));
  c.push_back(
      LogCase("LogLineTooLong",
              ReplaceLine(l, 3, "2,gnss,10.3," + std::string(70000, '1')), 3,
              "longer than"));
  c.push_back(Smooth("LogMissingFile", {}, "missing.csv", 0, "cannot open",
                     " --log={dir}/missing.csv"));
  c.push_back(LogCase("LogIsADirectory", kDirectory, 0, "directory"));
  c.push_back(LogCase("LogBeforePriorTime",
                      ReplaceLine(l, 3, "-1,gnss,10.3,3.9"), 3,
                      "before the prior's time"));
  // Decision (docs/errors.md): exact duplicates are rejected, also unsorted.
  c.push_back(LogCase("LogDuplicateRow",
                      "t,sensor,y1,y2\n2,gnss,10.3,3.9\n1,gnss,5.1,2.2\n"
                      "2,gnss,10.3,3.9\n",
                      4, "duplicate of line 2"));
  c.push_back(LogCase("LogTimesTooClose",
                      ReplaceLine(l, 3, "1.0000000000000002,gnss,10.3,3.9"), 3,
                      "at least 1e-9 s apart"));
  // (An integrated sensor's empty interval is no longer reachable from a
  // log: its first row opens its first interval, and its rows are at least
  // 1e-9 s apart, LogTimesTooClose.)

  // Truths and estimates (CSV).
  c.push_back(TruthCase("TruthColumnNotInState", "t,x1,x2,x5\n1,5,2,0\n", 1,
                        "x5 is not in the state"));
  c.push_back(TruthCase("TruthTimesNotIncreasing",
                        "t,x1,x2\n2,10,4\n1,5,2\n3,15,6\n", 3,
                        "times must increase"));
  c.push_back(TruthCase("TruthEqualTimes", "t,x1,x2\n1,5,2\n1,5,2\n", 3,
                        "times must increase"));
  c.push_back(TruthCase("TruthNanValue", "t,x1,x2\n1,5,2\n2,nan,4\n", 3,
                        "'nan' is not a finite number"));
  c.push_back(TruthCase("TruthInfTime", "t,x1,x2\ninf,5,2\n", 2,
                        "'inf' is not a finite number"));
  c.push_back(TruthCase("TruthMalformedNumber", "t,x1,x2\n1,5,2e\n", 2,
                        "'2e' is not a finite number"));
  c.push_back(TruthCase("TruthWrongCount", "t,x1,x2\n1,5,2\n2,10\n", 3,
                        "expected 3 values, got 2"));
  c.push_back(TruthCase("TruthNoHeader", "1,5,2\n", 1, "header must begin"));
  c.push_back(TruthCase("TruthHeaderOnly", "t,x1,x2\n", 0, "no rows"));
  c.push_back(TruthCase("TruthEmpty", "", 0, "empty"));
  c.push_back(TruthCase("TruthDuplicateColumn", "t,x1,x1\n1,5,2\n", 1,
                        "appears twice"));
  c.push_back(
      TruthCase("TruthTrailingComma", "t,x1,x2,\n1,5,2,\n", 1, "has no name"));
  c.push_back(TruthCase("TruthUnknownColumn", "t,x1,x2,speed\n1,5,2,1\n", 1,
                        "unknown column 'speed'"));
  c.push_back(TruthCase("TruthBinary", Binary(), 1, "not a text file"));
  c.push_back({"TruthMissingFile",
               "fgs_evaluate",
               {},
               "--estimates={dir}/est.csv --truth={dir}/missing.csv",
               "missing.csv",
               0,
               "cannot open",
               {}});
  c.push_back(EvaluateCase("EstimatesCovarianceNotPositiveDefinite", "est.csv",
                           Estimates("1,0,0,0,-1,0,0,1,0,1"), 3,
                           "not positive definite"));
  // Once a memory bomb: 13 million covariance names for x5204.
  c.push_back(EvaluateCase("EstimatesHugeColumnIndex", "est.csv",
                           "t,x1,x2,x5204,P11\n1,5,2,0,1\n", 1,
                           "x5204 is not a state column"));
  c.push_back(EvaluateCase("EstimatesCovarianceColumnsWrong", "est.csv",
                           "t,x1,x2,x3,x4,P11\n1,5,2,5,2,1\n", 1,
                           "covariance columns P11..P44"));

  // Flags.
  const std::vector<std::string> smooth_out = {"out.csv", "biases.csv"};
  const std::vector<std::string> sim_out = {"sim_log.csv", "sim_truth.csv"};
  const std::string sm = kSmoothArgs;
  const std::string si = kSimulateArgs;
  c.push_back(FlagCase("SmoothUnknownFlag", "fgs_smooth", sm + " --bogus=1",
                       "unknown command line flag 'bogus'", smooth_out));
  c.push_back(FlagCase("SmoothMaxIterationsZero", "fgs_smooth",
                       sm + " --max_iterations=0", "--max_iterations must be",
                       smooth_out));
  c.push_back(FlagCase("SmoothMaxIterationsNotANumber", "fgs_smooth",
                       sm + " --max_iterations=many", "illegal value 'many'",
                       smooth_out));
  c.push_back(FlagCase("SmoothMaxIterationsOverflow", "fgs_smooth",
                       sm + " --max_iterations=99999999999", "illegal value",
                       smooth_out));
  c.push_back(FlagCase("SmoothThreadsOutOfRange", "fgs_smooth",
                       sm + " --threads=1000", "--threads must be",
                       smooth_out));
  // Not smoother, filter or prior: a table of states to start from.
  c.push_back(FlagCase("SmoothInitialGuessFileMissing", "fgs_smooth",
                       sm + " --initial_guess=magic",
                       "magic: cannot open the file", smooth_out));
  c.push_back(FlagCase("SmoothUnknownSolver", "fgs_smooth", sm + " --solver=lm",
                       "--solver must be", smooth_out));
  c.push_back(FlagCase("SmoothBoolFlagValue", "fgs_smooth",
                       sm + " --allow_unconverged=maybe", "illegal value",
                       smooth_out));
  c.push_back(FlagCase("SmoothMissingOut", "fgs_smooth",
                       "--setup={dir}/setup.yaml --log={dir}/log.csv "
                       "--biases_out={dir}/biases.csv",
                       "--out is required", {"biases.csv"}));
  c.push_back(FlagCase("SmoothMissingSetup", "fgs_smooth",
                       "--log={dir}/log.csv --out={dir}/out.csv",
                       "--setup is required", {"out.csv"}));
  c.push_back(FlagCase("SmoothPositionalArgument", "fgs_smooth",
                       sm + " {dir}/log.csv", "unexpected argument",
                       smooth_out));
  // --out=log.csv would replace the log with the estimates.
  c.push_back(FlagCase("SmoothOutIsTheLog", "fgs_smooth",
                       sm + " --out={dir}/log.csv",
                       "--out is the same file as --log", {"biases.csv"}));
  c.push_back(FlagCase("SmoothOutIsTheLogByAnotherPath", "fgs_smooth",
                       sm + " --out={dir}/../" + "{base}/log.csv",
                       "--out is the same file as --log", {"biases.csv"}));
  c.push_back({"SmoothOutIsADirectory",
               "fgs_smooth",
               {{"out.csv", kDirectory}},
               sm,
               "out.csv",
               0,
               "--out is a directory",
               {"biases.csv"}});
  c.push_back(FlagCase("SmoothOutFolderMissing", "fgs_smooth",
                       sm + " --out={dir}/missing/out.csv", "--out: the folder",
                       {"biases.csv"}));
  c.push_back(FlagCase("SmoothTwoOutputsOneFile", "fgs_smooth",
                       sm + " --biases_out={dir}/out.csv",
                       "--biases_out and --out are the same file",
                       {"out.csv"}));
  c.push_back(FlagCase("SimulateLogIsTheSetup", "fgs_simulate",
                       si + " --log={dir}/setup.yaml",
                       "--log is the same file as --setup", {"sim_truth.csv"}));
  c.push_back(FlagCase("SimulateNegativeDuration", "fgs_simulate",
                       si + " --duration=-1", "--duration must be", sim_out));
  c.push_back(FlagCase("SimulateNanDuration", "fgs_simulate",
                       si + " --duration=nan", "--duration must be", sim_out));
  c.push_back(FlagCase("SimulateDurationTooLong", "fgs_simulate",
                       si + " --duration=1e9", "--duration must be", sim_out));
  c.push_back(FlagCase("SimulateDurationNotANumber", "fgs_simulate",
                       si + " --duration=ten", "illegal value 'ten'", sim_out));
  c.push_back(FlagCase("SimulateNegativeReversionTime", "fgs_simulate",
                       si + " --reversion_time=-5", "--reversion_time must be",
                       sim_out));
  c.push_back(FlagCase("SimulateNanReversionTime", "fgs_simulate",
                       si + " --reversion_time=nan", "--reversion_time must be",
                       sim_out));
  c.push_back(FlagCase("SimulateNegativeSeed", "fgs_simulate",
                       si + " --seed=-1", "illegal value", sim_out));
  c.push_back(FlagCase("SimulateMissingTruth", "fgs_simulate",
                       "--setup={dir}/setup.yaml --duration=10 "
                       "--log={dir}/sim_log.csv",
                       "--truth is required", {"sim_log.csv"}));
  c.push_back({"SimulateTooManyRows",
               "fgs_simulate",
               {{"setup.yaml", s + "    rate: 1e6\n"}},
               si + " --duration=1e5",
               "setup.yaml",
               0,
               "more than 5e7",
               sim_out});
  // fgs_window (rows in file order, streamed) and fgs_calibrate: run when
  // they are built.
  const std::vector<std::string> window_out = {"out.csv", "lagged.csv"};
  const std::string wi =
      "--setup={dir}/setup.yaml --log={dir}/log.csv --out={dir}/out.csv "
      "--lagged_out={dir}/lagged.csv";
  auto window_case = [&](std::string name,
                         std::map<std::string, std::string> files,
                         std::string file, int line, std::string fault,
                         std::string extra = " --window=3") {
    return BadInput{std::move(name),  "fgs_window",    std::move(files),
                    wi + extra,       std::move(file), line,
                    std::move(fault), window_out};
  };
  c.push_back(window_case("WindowLogMalformedNumber",
                          {{"log.csv", ReplaceLine(l, 3, "2,gnss,10.3x,3.9")}},
                          "log.csv", 3, "'10.3x' is not a finite number"));
  c.push_back(window_case("WindowLogUnknownSensor",
                          {{"log.csv", ReplaceLine(l, 4, "3,radar,1,2")}},
                          "log.csv", 4, "unknown sensor 'radar'"));
  c.push_back(window_case("WindowLogBeforePriorTime",
                          {{"log.csv", ReplaceLine(l, 3, "-1,gnss,10.3,3.9")}},
                          "log.csv", 3, "before the prior's time"));
  c.push_back(window_case("WindowLogDuplicateRow",
                          {{"log.csv", ReplaceLine(l, 3, "1,gnss,5.1,2.2")}},
                          "log.csv", 3, "duplicate of line 2"));
  c.push_back(window_case(
      "WindowLogTimesTooClose",
      {{"log.csv", ReplaceLine(l, 3, "1.0000000000000002,gnss,10.3,3.9")}},
      "log.csv", 3, "at least 1e-9 s apart"));
  c.push_back(window_case("WindowLogHeaderOnly",
                          {{"log.csv", "t,sensor,y1,y2\n"}}, "log.csv", 0,
                          "no rows"));
  c.push_back(window_case(
      "WindowSetupNonSpdR",
      {{"setup.yaml", ReplaceLine(s, 10, "    R: [[1, 2], [2, 1]]")}},
      "setup.yaml", 10, "not symmetric positive definite"));
  c.push_back(window_case("WindowBothWindowAndLag", {}, "", 0,
                          "exactly one of --window", " --window=3 --lag=2"));
  c.push_back(window_case("WindowOutIsTheLog", {}, "", 0,
                          "--lagged_out is the same file as --log",
                          " --window=3 --lagged_out={dir}/log.csv"));
  c.push_back(window_case("WindowZeroStates", {}, "", 0,
                          "--window must be at least 1", " --window=0"));
  c.push_back(window_case("WindowNegativeLag", {}, "", 0, "--lag must be",
                          " --lag=-1"));
  const std::string ca =
      "--setup={dir}/cal_setup.yaml --logs={dir}/log.csv "
      "--out={dir}/calibrated.yaml";
  auto calibrate_case =
      [&](std::string name, std::map<std::string, std::string> files,
          std::string file, int line, std::string fault, std::string args) {
        return BadInput{std::move(name),  "fgs_calibrate",    std::move(files),
                        std::move(args),  std::move(file),    line,
                        std::move(fault), {"calibrated.yaml"}};
      };
  c.push_back(
      calibrate_case("CalibrateLogMalformedNumber",
                     {{"log.csv", ReplaceLine(l, 3, "2,gnss,10.3x,3.9")}},
                     "log.csv", 3, "'10.3x' is not a finite number", ca));
  c.push_back(calibrate_case(
      "CalibrateSetupNegativeStd",
      {{"cal_setup.yaml",
        ReplaceLine(kCalibrationSetup, 6, "  std: [2, -2, 1, 1]")}},
      "cal_setup.yaml", 6, "std must be positive", ca));
  c.push_back(calibrate_case("CalibrateTruthNotIncreasing",
                             {{"truth.csv", "t,x1,x2\n2,10,4\n1,5,2\n"}},
                             "truth.csv", 3, "times must increase",
                             ca + " --truths={dir}/truth.csv"));
  c.push_back(calibrate_case("CalibrateMissingLog", {}, "missing.csv", 0,
                             "cannot open", ca + " --logs={dir}/missing.csv"));
  c.push_back(calibrate_case(
      "CalibrateTruthCountMismatch", {}, "", 0, "--truths names 1 file(s)",
      ca + " --logs={dir}/log.csv,{dir}/log.csv --truths={dir}/truth.csv"));
  c.push_back(calibrate_case("CalibrateEmptyLogName", {}, "", 0,
                             "empty file name",
                             ca + " --logs={dir}/log.csv,,{dir}/log.csv"));

  c.push_back(FlagCase("EvaluateMissingTruth", "fgs_evaluate",
                       "--estimates={dir}/est.csv", "--truth is required", {}));
  c.push_back(FlagCase("EvaluatePositionalArgument", "fgs_evaluate",
                       std::string(kEvaluateArgs) + " extra",
                       "unexpected argument 'extra'", {}));
  return c;
}

// Replaces {dir} by the case's folder and {base} by its last component.
std::string Expand(std::string text, const std::string& dir) {
  const std::string base = dir.substr(dir.find_last_of('/') + 1);
  for (size_t p = text.find("{base}"); p != std::string::npos;
       p = text.find("{base}", p + base.size())) {
    text.replace(p, 6, base);
  }
  for (size_t p = text.find("{dir}"); p != std::string::npos;
       p = text.find("{dir}", p + dir.size())) {
    text.replace(p, 5, dir);
  }
  return text;
}

std::set<std::string> ListDir(const std::string& dir) {
  std::set<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    names.insert(entry.path().filename().string());
  }
  return names;
}

// Writes the default files and the case's own into dir.
void WriteFiles(const BadInput& c, const std::string& dir) {
  std::map<std::string, std::string> files = {
      {"setup.yaml", kSetup},
      {"cal_setup.yaml", kCalibrationSetup},
      {"log.csv", kLog},
      {"truth.csv", kTruth},
      {"est.csv", Estimates()}};
  for (const auto& [name, text] : c.files) files[name] = text;
  for (const auto& [name, text] : files) {
    if (text == kDirectory) {
      std::filesystem::create_directory(dir + "/" + name);
    } else {
      WriteText(dir + "/" + name, text);
    }
  }
}

class BadInputTest : public ::testing::TestWithParam<BadInput> {};

TEST_P(BadInputTest, FailsWithOneLineNamingFileLineAndFault) {
  const BadInput& c = GetParam();
  if (!FileExists(testing::BinaryDir() + "/" + c.program)) {
    GTEST_SKIP() << c.program << " is not built";
  }
  for (const bool earlier_outputs : {false, true}) {
    SCOPED_TRACE(earlier_outputs ? "with earlier output files"
                                 : "without earlier output files");
    const std::string dir = testing::MakeTempDir();
    WriteFiles(c, dir);
    std::map<std::string, std::string> earlier;
    if (earlier_outputs) {
      for (const std::string& name : c.outputs) {
        earlier[name] = "an earlier " + name + "\n";
        WriteText(dir + "/" + name, earlier[name]);
      }
    }
    const std::set<std::string> before = ListDir(dir);

    const testing::RunResult r = RunProgram(c.program, Expand(c.args, dir));
    if (!earlier_outputs) {  // the catalogue of docs/errors.md comes from here
      std::string message = r.err;
      for (size_t p = message.find(dir); p != std::string::npos;
           p = message.find(dir)) {
        message.replace(p, dir.size(), "DIR");
      }
      std::cout << "[ message  ] " << c.name << ": " << message;
    }

    EXPECT_NE(r.exit_code, 0) << r.err;
    EXPECT_LT(r.exit_code, 128) << "killed by a signal: " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1)
        << "stderr must be exactly one line:\n"
        << r.err;
    EXPECT_TRUE(!r.err.empty() && r.err.back() == '\n') << r.err;
    if (!c.file.empty()) {
      const std::string where =
          dir + "/" + c.file +
          (c.line > 0 ? ":" + std::to_string(c.line) + ": " : ": ");
      EXPECT_NE(r.err.find(where), std::string::npos)
          << "expected '" << where << "' in: " << r.err;
    }
    EXPECT_NE(r.err.find(c.fault), std::string::npos)
        << "expected '" << c.fault << "' in: " << r.err;
    // No output created, no temporary left, earlier outputs intact.
    EXPECT_EQ(ListDir(dir), before);
    for (const auto& [name, text] : earlier) {
      EXPECT_EQ(ReadText(dir + "/" + name), text) << name;
    }
    std::filesystem::remove_all(dir);
  }
}

INSTANTIATE_TEST_SUITE_P(AllClasses, BadInputTest, ::testing::ValuesIn(Cases()),
                         [](const ::testing::TestParamInfo<BadInput>& info) {
                           return info.param.name;
                         });

TEST(BadInputCases, AtLeastThirtyDistinctCases) {
  const std::vector<BadInput> cases = Cases();
  std::set<std::string> names;
  for (const BadInput& c : cases) names.insert(c.name);
  EXPECT_EQ(names.size(), cases.size()) << "case names must be distinct";
  EXPECT_GE(cases.size(), 30u);
}

// Degenerate geometry: the range and bearing from a sensor have no
// derivative at the sensor's own position. A prior mean exactly there must
// not put a NaN into the problem: the smoother runs and writes finite
// numbers.
constexpr char kSensorsAtPrior[] =
    "state: cv\n"
    "motion: {q: 0.1}\n"
    "prior:\n"
    "  t: 0.0\n"
    "  mean: [10, 10, 0, 0]\n"
    "  std: [3, 3, 0.5, 0.5]\n"
    "sensors:\n"
    "  beacon:\n"
    "    type: range\n"
    "    position: [10, 10]\n"
    "    std: [0.3]\n"
    "  radar:\n"
    "    type: range_bearing\n"
    "    position: [10, 10]\n"
    "    std: [0.3, 0.01]\n"
    "  compass:\n"
    "    type: bearing\n"
    "    position: [10, 10]\n"
    "    std: [0.01]\n";

void ExpectFiniteEstimates(const std::string& path, int min_rows) {
  StateTable table;
  const Status s = ReadStateTable(path, 4, &table);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_TRUE(table.has_cov);
  ASSERT_GE(static_cast<int>(table.t.size()), min_rows);
  for (size_t k = 0; k < table.t.size(); ++k) {
    EXPECT_TRUE(table.x[k].allFinite()) << "t=" << table.t[k];
    EXPECT_TRUE(table.P[k].allFinite()) << "t=" << table.t[k];
    EXPECT_GT(table.P[k].diagonal().minCoeff(), 0.0) << "t=" << table.t[k];
  }
}

TEST(DegenerateGeometry, PriorMeanOnTheSensorSmoothsToFiniteNumbers) {
  const std::string dir = testing::MakeTempDir();
  WriteText(dir + "/setup.yaml", kSensorsAtPrior);
  // Rows at the prior's time (where the initial guess sits on the sensor)
  // and later, with the range and bearing measured as zero.
  WriteText(dir + "/log.csv",
            "t,sensor,y1,y2\n"
            "0,beacon,0\n0,radar,0,0\n0,compass,0\n"
            "1,beacon,0\n1,radar,0,0\n2,compass,0\n");
  const auto r =
      RunProgram("fgs_smooth", "--setup=" + dir + "/setup.yaml --log=" + dir +
                                   "/log.csv --out=" + dir + "/out.csv");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // Nothing on stderr but the fit report's warnings (a handful of rows
  // measured as exactly zero fit far better than their noise says).
  std::istringstream err(r.err);
  for (std::string line; std::getline(err, line);) {
    EXPECT_EQ(line.rfind("fgs_smooth: warning: ", 0), 0u) << line;
    EXPECT_NE(line.find(" does not fit: chi2/dof "), std::string::npos) << line;
  }
  ExpectFiniteEstimates(dir + "/out.csv", 3);
  std::filesystem::remove_all(dir);
}

TEST(DegenerateGeometry, RangesPullingTheStateOntoTheSensorStayFinite) {
  // The prior mean is off the sensor, the rows (range 0) pull the state onto
  // it, where the cost has a cone-shaped minimum without a derivative. The
  // solver need not converge there, but nothing may be NaN: with
  // --allow_unconverged the result is written, finite.
  const std::string dir = testing::MakeTempDir();
  WriteText(dir + "/setup.yaml",
            "state: cv\nmotion: {q: 0.1}\nprior:\n  mean: [1, 1, 0, 0]\n"
            "  std: [3, 3, 0.5, 0.5]\nsensors:\n  beacon:\n    type: range\n"
            "    std: [0.01]\n  radar:\n    type: range_bearing\n"
            "    std: [0.01, 0.01]\n");
  WriteText(dir + "/log.csv",
            "t,sensor,y1,y2\n1,beacon,0\n2,beacon,0\n3,radar,0,0\n");
  const auto r =
      RunProgram("fgs_smooth", "--setup=" + dir + "/setup.yaml --log=" + dir +
                                   "/log.csv --out=" + dir +
                                   "/out.csv --allow_unconverged");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ExpectFiniteEstimates(dir + "/out.csv", 4);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace fgs
