// tools/plot_fgs.py on the example scenarios, and fgs_evaluate --plot_dir:
// every expected PNG is written, is a well-formed PNG (signature, chunks
// with valid CRCs, IHDR first, IDAT, IEND last) and has the size in pixels
// its figure size times the dpi gives.

#include <stdlib.h>
#include <sys/wait.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "tests/test_util.h"

namespace fgs::testing {
namespace {

// The figure sizes in inches, as tools/plot_fgs.py's FIGSIZE sets them.
const std::map<std::string, std::pair<int, int>>& FigureInches() {
  static const auto* sizes = new std::map<std::string, std::pair<int, int>>{
      {"trajectory", {8, 6}}, {"errors", {10, 8}}, {"nees", {10, 5}},
      {"biases", {10, 7}},    {"window", {12, 7}}, {"residuals", {10, 7}}};
  return *sizes;
}

std::string PlotTool() {
  return "/usr/bin/python3 " + SourceDir() + "/tools/plot_fgs.py";
}

uint32_t Crc32(const unsigned char* data, size_t n) {
  static uint32_t table[256];
  static bool ready = false;
  if (!ready) {
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      table[i] = c;
    }
    ready = true;
  }
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 0; i < n; ++i) c = table[(c ^ data[i]) & 0xFF] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

uint32_t BigEndian32(const unsigned char* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) |
         (uint32_t{p[2]} << 8) | uint32_t{p[3]};
}

struct Png {
  std::string error;  // empty when the file is a well-formed PNG
  int width = 0, height = 0;
};

// Reads a PNG's structure: the signature, every chunk's length and CRC,
// IHDR first (width, height, a valid bit depth and colour type), at least one
// IDAT, IEND last.
Png ReadPng(const std::string& path) {
  Png png;
  const std::string text = ReadText(path);
  const auto* d = reinterpret_cast<const unsigned char*>(text.data());
  const size_t n = text.size();
  static const unsigned char kSignature[8] = {0x89, 'P',  'N',  'G',
                                              '\r', '\n', 0x1A, '\n'};
  if (n < 8 || std::string(text, 0, 8) !=
                   std::string(reinterpret_cast<const char*>(kSignature), 8)) {
    png.error = "no PNG signature";
    return png;
  }
  size_t pos = 8;
  int chunks = 0, idat = 0;
  std::string last;
  while (pos < n) {
    if (pos + 12 > n) {
      png.error = "truncated chunk header";
      return png;
    }
    const uint32_t length = BigEndian32(d + pos);
    if (length > n - pos - 12) {
      png.error = "chunk longer than the file";
      return png;
    }
    const std::string type(text, pos + 4, 4);
    const uint32_t crc = BigEndian32(d + pos + 8 + length);
    if (Crc32(d + pos + 4, length + 4) != crc) {
      png.error = "bad CRC in chunk " + type;
      return png;
    }
    if (chunks == 0) {
      if (type != "IHDR" || length != 13) {
        png.error = "the first chunk is not a 13-byte IHDR";
        return png;
      }
      png.width = static_cast<int>(BigEndian32(d + pos + 8));
      png.height = static_cast<int>(BigEndian32(d + pos + 12));
      const int depth = d[pos + 16], colour = d[pos + 17];
      if (depth != 8 && depth != 16 && depth != 1 && depth != 2 && depth != 4) {
        png.error = "bad bit depth";
        return png;
      }
      if (colour != 0 && colour != 2 && colour != 3 && colour != 4 &&
          colour != 6) {
        png.error = "bad colour type";
        return png;
      }
    }
    if (type == "IDAT") ++idat;
    last = type;
    ++chunks;
    pos += 12 + length;
  }
  if (idat == 0) png.error = "no IDAT chunk";
  if (last != "IEND") png.error = "the last chunk is not IEND";
  return png;
}

void ExpectPng(const std::string& dir, const std::string& name, double dpi) {
  const std::string path = dir + "/" + name + ".png";
  ASSERT_TRUE(FileExists(path)) << path;
  const Png png = ReadPng(path);
  EXPECT_EQ(png.error, "") << path;
  const auto [w, h] = FigureInches().at(name);
  EXPECT_EQ(png.width, static_cast<int>(w * dpi + 0.5)) << path;
  EXPECT_EQ(png.height, static_cast<int>(h * dpi + 0.5)) << path;
}

class PlotScenario : public ::testing::TestWithParam<const char*> {};

// Smooths the scenario (and runs the window on it), plots everything, and
// checks each PNG; biases.png only where the setup has a bias or scale.
TEST_P(PlotScenario, WritesEveryPlot) {
  const std::string name = GetParam();
  const std::string data = SourceDir() + "/data/" + name;
  const std::string dir = MakeTempDir();
  const RunResult smooth = RunProgram(
      "fgs_smooth", "--setup=" + data + "/setup.yaml --log=" + data +
                        "/log.csv --out=" + dir +
                        "/est.csv --biases_out=" + dir + "/biases.csv --quiet");
  ASSERT_EQ(smooth.exit_code, 0) << smooth.err;
  const RunResult window =
      RunProgram("fgs_window", "--setup=" + data + "/setup.yaml --log=" + data +
                                   "/log.csv --out=" + dir +
                                   "/filtered.csv --lagged_out=" + dir +
                                   "/lagged.csv --window=10");
  ASSERT_EQ(window.exit_code, 0) << window.err;

  const double dpi = 50;
  const std::string common = " --setup=" + data + "/setup.yaml --log=" + data +
                             "/log.csv --truth=" + data +
                             "/truth.csv --dpi=50 ";
  const std::string plots = dir + "/plots";
  const RunResult plot =
      RunShell(PlotTool() + common + "--estimates=" + dir +
               "/est.csv --biases=" + dir + "/biases.csv --out_dir=" + plots);
  ASSERT_EQ(plot.exit_code, 0) << plot.err;
  for (const char* png : {"trajectory", "errors", "nees", "residuals"}) {
    ExpectPng(plots, png, dpi);
  }
  if (name == "beacons") {
    // No bias or scale in the setup: an empty biases file, no plot.
    EXPECT_FALSE(FileExists(plots + "/biases.png"));
  } else {
    ExpectPng(plots, "biases", dpi);
  }
  EXPECT_FALSE(FileExists(plots + "/window.png"));  // no --lagged

  const std::string wplots = dir + "/window_plots";
  const RunResult wplot = RunShell(PlotTool() + common + "--estimates=" + dir +
                                   "/filtered.csv --lagged=" + dir +
                                   "/lagged.csv --out_dir=" + wplots);
  ASSERT_EQ(wplot.exit_code, 0) << wplot.err;
  ExpectPng(wplots, "window", dpi);
  ExpectPng(wplots, "trajectory", dpi);
  std::filesystem::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Scenarios, PlotScenario,
                         ::testing::Values("radar", "turn", "beacons"));

// Positions-only truth, no setup, no log: the trajectory, errors and a
// position NEES, nothing else.
TEST(PlotTool, PositionsOnlyTruthWithoutSetup) {
  const std::string data = SourceDir() + "/data/gnss";
  const std::string dir = MakeTempDir();
  const RunResult smooth = RunProgram(
      "fgs_smooth", "--setup=" + data + "/setup.yaml --log=" + data +
                        "/log.csv --out=" + dir + "/est.csv --quiet");
  ASSERT_EQ(smooth.exit_code, 0) << smooth.err;
  // t,x1,x2 from the full truth, every other row (interpolated to the
  // estimates' times).
  std::string truth = "t,x1,x2\n";
  const std::string full = ReadText(data + "/truth.csv");
  size_t pos = full.find('\n') + 1;
  for (int row = 0; pos < full.size(); ++row) {
    const size_t end = full.find('\n', pos);
    const std::string line = full.substr(pos, end - pos);
    if (row % 2 == 0 && !line.empty()) {
      size_t c = line.find(',');
      c = line.find(',', c + 1);
      c = line.find(',', c + 1);
      truth += line.substr(0, c) + "\n";
    }
    if (end == std::string::npos) break;
    pos = end + 1;
  }
  WriteText(dir + "/truth12.csv", truth);
  const RunResult plot =
      RunShell(PlotTool() + " --estimates=" + dir + "/est.csv --truth=" + dir +
               "/truth12.csv --dpi=40 --out_dir=" + dir + "/plots");
  ASSERT_EQ(plot.exit_code, 0) << plot.err;
  for (const char* png : {"trajectory", "errors", "nees"}) {
    ExpectPng(dir + "/plots", png, 40);
  }
  for (const char* png : {"biases", "window", "residuals"}) {
    EXPECT_FALSE(FileExists(dir + "/plots/" + png + ".png")) << png;
  }
  std::filesystem::remove_all(dir);
}

// A bad input: one line naming the file and line, exit 1, no PNG.
TEST(PlotTool, BadInputIsOneLineError) {
  const std::string dir = MakeTempDir();
  WriteText(dir + "/est.csv", "t,x1,x2,x3,x4\n0,0,0,1,1\n1,1,abc,1,1\n");
  const RunResult plot = RunShell(PlotTool() + " --estimates=" + dir +
                                  "/est.csv --out_dir=" + dir + "/plots");
  EXPECT_EQ(plot.exit_code, 1);
  EXPECT_NE(plot.err.find("est.csv:3:"), std::string::npos) << plot.err;
  EXPECT_EQ(plot.err.find('\n'), plot.err.size() - 1) << plot.err;
  EXPECT_FALSE(FileExists(dir + "/plots/trajectory.png"));
  std::filesystem::remove_all(dir);
}

// The chi-square quantile without scipy (Wilson-Hilferty, refined) against
// known values.
TEST(PlotTool, ChiSquareQuantileWithoutScipy) {
  const RunResult r = RunShell(
      "/usr/bin/python3 -B -c \"import sys; sys.path.insert(0, '" +
      SourceDir() +
      "/tools'); import plot_fgs as p; "
      "cases = [(0.025, 2, 0.0506356159685798), (0.975, 2, 7.37775890822787),"
      " (0.975, 4, 11.1432867818778), (0.025, 1, 0.000982069117175256),"
      " (0.975, 1200, 1297.89827633681)]; "
      "bad = [c for c in cases if abs(p.chi2_quantile_refined(c[0], c[1])"
      " - c[2]) > 1e-9 * c[2]]; "
      "wh = p.chi2_quantile_wilson_hilferty(0.975, 4); "
      "sys.exit(1 if bad or abs(wh - 11.143) > 0.05 else 0)\"");
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
}

TEST(FgsEvaluate, PlotDirWritesThePlots) {
  const std::string data = SourceDir() + "/data/radar";
  const std::string dir = MakeTempDir();
  const RunResult smooth = RunProgram(
      "fgs_smooth", "--setup=" + data + "/setup.yaml --log=" + data +
                        "/log.csv --out=" + dir + "/est.csv --quiet");
  ASSERT_EQ(smooth.exit_code, 0) << smooth.err;
  // The default: ../tools beside the program, which holds when the build
  // folder is in the source tree (build/, build-asan/).
  std::error_code ec;
  if (std::filesystem::canonical(BinaryDir() + "/..", ec) !=
      std::filesystem::canonical(SourceDir(), ec)) {
    GTEST_SKIP() << "the build folder is not in the source tree";
  }
  unsetenv("FGS_TOOLS_DIR");
  const RunResult ev = RunProgram(
      "fgs_evaluate", "--estimates=" + dir + "/est.csv --truth=" + data +
                          "/truth.csv --setup=" + data +
                          "/setup.yaml --plot_dir=" + dir + "/plots");
  ASSERT_EQ(ev.exit_code, 0) << ev.err;
  EXPECT_NE(ev.out.find("position_rmse"), std::string::npos) << ev.out;
  for (const char* png : {"trajectory", "errors", "nees"}) {
    ExpectPng(dir + "/plots", png, 100);  // the default dpi
  }
  std::filesystem::remove_all(dir);
}

TEST(FgsEvaluate, PlotFailureIsOneLineError) {
  const std::string data = SourceDir() + "/data/radar";
  const std::string dir = MakeTempDir();
  const RunResult smooth = RunProgram(
      "fgs_smooth", "--setup=" + data + "/setup.yaml --log=" + data +
                        "/log.csv --out=" + dir + "/est.csv --quiet");
  ASSERT_EQ(smooth.exit_code, 0) << smooth.err;
  const std::string args = "--estimates=" + dir + "/est.csv --truth=" + data +
                           "/truth.csv --plot_dir=" + dir + "/plots";

  // A plot tool that fails.
  const std::string tools = dir + "/tools";
  ASSERT_EQ(RunShell("mkdir " + tools).exit_code, 0);
  WriteText(tools + "/plot_fgs.py",
            "import sys\nprint('something first', file=sys.stderr)\n"
            "print('plot_fgs.py: error: it broke', file=sys.stderr)\n"
            "sys.exit(3)\n");
  setenv("FGS_TOOLS_DIR", tools.c_str(), 1);
  RunResult ev = RunProgram("fgs_evaluate", args);
  EXPECT_EQ(ev.exit_code, 1);
  EXPECT_NE(ev.err.find("plotting failed"), std::string::npos) << ev.err;
  EXPECT_NE(ev.err.find("status 3: plot_fgs.py: error: it broke"),
            std::string::npos)
      << ev.err;
  EXPECT_EQ(ev.err.find('\n'), ev.err.size() - 1) << ev.err;

  // No plot tool where FGS_TOOLS_DIR says: found out before evaluating.
  const std::string empty = dir + "/empty";
  ASSERT_EQ(RunShell("mkdir " + empty).exit_code, 0);
  setenv("FGS_TOOLS_DIR", empty.c_str(), 1);
  ev = RunProgram("fgs_evaluate", args);
  unsetenv("FGS_TOOLS_DIR");
  EXPECT_EQ(ev.exit_code, 1);
  EXPECT_NE(ev.err.find("has no plot_fgs.py"), std::string::npos) << ev.err;
  EXPECT_EQ(ev.out, "");
  EXPECT_EQ(ev.err.find('\n'), ev.err.size() - 1) << ev.err;
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace fgs::testing
