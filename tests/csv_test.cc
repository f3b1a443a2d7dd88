// CSV numbers and lines: what is written reads back bit-identical (shortest
// round-trip output, correctly rounded input), the parser takes decimal
// numbers only, and the line reader keeps its limits with its large buffer.

#include "problems/csv.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "gtest/gtest.h"
#include "problems/log.h"
#include "problems/output_file.h"
#include "problems/setup.h"
#include "problems/trajectory.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

bool SameBits(double a, double b) { return std::memcmp(&a, &b, 8) == 0; }

TEST(ParseFiniteDouble, ReadsShortestOutputBackBitIdentical) {
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<uint64_t> bits;
  int checked = 0;
  for (int i = 0; i < 200000; ++i) {
    uint64_t b = bits(rng);
    double v;
    std::memcpy(&v, &b, 8);
    if (!std::isfinite(v)) continue;
    double back = 0.0;
    ASSERT_TRUE(ParseFiniteDouble(FormatDouble(v), &back)) << FormatDouble(v);
    ASSERT_TRUE(SameBits(v, back)) << FormatDouble(v);
    ++checked;
  }
  EXPECT_GT(checked, 190000);
  for (double v : {0.0, -0.0, 5e-324, 1.7976931348623157e308, 0.1, 1.0 / 3}) {
    double back = 1.0;
    ASSERT_TRUE(ParseFiniteDouble(FormatDouble(v), &back));
    EXPECT_TRUE(SameBits(v, back)) << FormatDouble(v);
  }
}

TEST(ParseFiniteDouble, TakesDecimalNumbersOnly) {
  double v = 0.0;
  EXPECT_TRUE(ParseFiniteDouble("+1.5", &v));
  EXPECT_EQ(v, 1.5);
  EXPECT_TRUE(ParseFiniteDouble(".5e1", &v));
  EXPECT_EQ(v, 5.0);
  EXPECT_TRUE(ParseFiniteDouble("1e-400", &v));  // underflow: a small number
  EXPECT_EQ(v, 0.0);
  for (const char* bad :
       {"", "+", "+-1", "++1", "1e400", "-1e400", "inf", "nan", "0x1p3", " 1",
        "1 ", "1,5", "1e", "--1", "1.2.3", "e5"}) {
    EXPECT_FALSE(ParseFiniteDouble(bad, &v)) << "'" << bad << "'";
  }
}

TEST(WriteEstimates, ReadsBackBitIdentical) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, 1.0);
  const int n = 5000;
  std::vector<double> t(n);
  std::vector<Eigen::VectorXd> x(n, Eigen::VectorXd(4));
  std::vector<Eigen::MatrixXd> P(n, Eigen::MatrixXd(4, 4));
  for (int k = 0; k < n; ++k) {
    t[k] = 0.1 * k + 1e-7 * noise(rng);
    for (int i = 0; i < 4; ++i) x[k][i] = std::exp(20 * noise(rng));
    const Eigen::MatrixXd a =
        Eigen::MatrixXd::NullaryExpr(4, 4, [&]() { return noise(rng); });
    P[k] = a * a.transpose();
  }
  t[0] = 0.0;
  const std::string path = testing::MakeTempDir() + "/est.csv";
  ASSERT_TRUE(WriteEstimates(path, t, x, P).ok());
  StateTable table;
  const Status s = ReadStateTable(path, 4, &table);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_EQ(table.t.size(), t.size());
  for (int k = 0; k < n; ++k) {
    ASSERT_TRUE(SameBits(table.t[k], t[k])) << k;
    for (int i = 0; i < 4; ++i) ASSERT_TRUE(SameBits(table.x[k][i], x[k][i]));
  }
}

TEST(WriteLog, ReadsBackBitIdenticalAcrossTheBufferSize) {
  // Far more than 1 MB of text, so the writer flushes and the reader
  // refills many times, and rows straddle the buffers' edges.
  fgs::Setup setup;
  ASSERT_TRUE(ParseSetup("state: cv\nmotion: {q: 1}\nprior: {t: 0, mean: [0, "
                         "0, 0, 0], std: [1, 1, 1, 1]}\nsensors:\n  gnss: "
                         "{type: gnss_position, std: [1, 1]}\n",
                         "s.yaml", &setup)
                  .ok());
  std::mt19937_64 rng(4);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<Measurement> rows(60000);
  for (size_t i = 0; i < rows.size(); ++i) {
    rows[i].t = 0.01 * (i + 1);
    rows[i].sensor = 0;
    rows[i].dim = 2;
    rows[i].y[0] = 1e3 * noise(rng);
    rows[i].y[1] = noise(rng) / 7;
  }
  const std::string path = testing::MakeTempDir() + "/log.csv";
  ASSERT_TRUE(WriteLog(path, setup, rows).ok());
  std::vector<Measurement> back;
  const Status s = ReadLog(path, setup, &back);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_EQ(back.size(), rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    ASSERT_TRUE(SameBits(back[i].t, rows[i].t));
    ASSERT_TRUE(SameBits(back[i].y[0], rows[i].y[0]));
    ASSERT_TRUE(SameBits(back[i].y[1], rows[i].y[1]));
    ASSERT_EQ(back[i].line, static_cast<int>(i) + 2);  // after the header
  }
}

TEST(LineReader, CountsLinesSkipsBlanksAndKeepsItsLimits) {
  const std::string dir = testing::MakeTempDir();
  testing::WriteText(dir + "/a.csv", "\xEF\xBB\xBFone\n\n  \r\ntwo\r\nthree");
  LineReader reader(dir + "/a.csv");
  std::string line;
  ASSERT_TRUE(reader.Next(&line));
  EXPECT_EQ(line, "one");
  EXPECT_EQ(reader.line_number(), 1);
  ASSERT_TRUE(reader.Next(&line));
  EXPECT_EQ(line, "two\r");
  EXPECT_EQ(reader.line_number(), 4);
  ASSERT_TRUE(reader.Next(&line));  // the last line, without a newline
  EXPECT_EQ(line, "three");
  EXPECT_FALSE(reader.Next(&line));
  EXPECT_TRUE(reader.status().ok());

  testing::WriteText(dir + "/long.csv", "a\n" + std::string(70000, 'x') + "\n");
  LineReader long_reader(dir + "/long.csv");
  ASSERT_TRUE(long_reader.Next(&line));
  EXPECT_FALSE(long_reader.Next(&line));
  EXPECT_NE(long_reader.status().message().find("long.csv:2: line is longer"),
            std::string::npos)
      << long_reader.status().message();

  std::string nul = "ok\nbad";
  nul += '\0';
  nul += "line\n";
  testing::WriteText(dir + "/nul.csv", nul);
  LineReader nul_reader(dir + "/nul.csv");
  ASSERT_TRUE(nul_reader.Next(&line));
  EXPECT_FALSE(nul_reader.Next(&line));
  EXPECT_NE(nul_reader.status().message().find("nul.csv:2: not a text file"),
            std::string::npos)
      << nul_reader.status().message();

  LineReader zero("/dev/zero");
  EXPECT_FALSE(zero.Next(&line));
  EXPECT_NE(zero.status().message().find("NUL"), std::string::npos)
      << zero.status().message();
}

}  // namespace
}  // namespace fgs
