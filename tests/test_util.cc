#include "tests/test_util.h"

#include <stdlib.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "gtest/gtest.h"

namespace fgs::testing {

std::string TestDataDir() { return FGS_SOURCE_DIR "/tests/data"; }
std::string SourceDir() { return FGS_SOURCE_DIR; }
std::string BinaryDir() { return FGS_BINARY_DIR; }

std::string MakeTempDir() {
  const char* base = getenv("TMPDIR");
  std::string tmpl = std::string(base ? base : "/tmp") + "/fgs_test_XXXXXX";
  char* dir = mkdtemp(tmpl.data());
  EXPECT_NE(dir, nullptr);
  return tmpl;
}

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  ASSERT_TRUE(out.good()) << path;
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

bool FileExists(const std::string& path) {
  struct stat st;
  return stat(path.c_str(), &st) == 0;
}

RunResult RunShell(const std::string& command) {
  const std::string dir = MakeTempDir();
  const std::string out = dir + "/stdout", err = dir + "/stderr";
  const std::string cmd = command + " >" + out + " 2>" + err + " </dev/null";
  RunResult r;
  const int status = std::system(cmd.c_str());
  r.exit_code =
      WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = ReadText(out);
  r.err = ReadText(err);
  std::remove(out.c_str());
  std::remove(err.c_str());
  std::remove(dir.c_str());
  return r;
}

RunResult RunProgram(const std::string& program, const std::string& args) {
  return RunShell(BinaryDir() + "/" + program + " " + args);
}

bool SameWordsAndNumbers(const std::string& expected, const std::string& actual,
                         double rel_tol) {
  static const std::regex number(R"([-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)");
  auto split = [&](const std::string& s, std::vector<double>* values) {
    values->clear();
    std::string words;
    std::size_t last = 0;
    for (auto it = std::sregex_iterator(s.begin(), s.end(), number);
         it != std::sregex_iterator(); ++it) {
      words += s.substr(last, it->position() - last) + "#";
      values->push_back(std::strtod(it->str().c_str(), nullptr));
      last = it->position() + it->length();
    }
    return words + s.substr(last);
  };
  std::vector<double> a, b;
  if (split(expected, &a) != split(actual, &b)) return false;
  if (rel_tol < 0) return true;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::abs(a[i] - b[i]) > rel_tol * std::max(std::abs(a[i]), 1e-6)) {
      return false;
    }
  }
  return true;
}

void ExpectNear(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, double tol,
                const std::string& what) {
  ASSERT_EQ(a.rows(), b.rows()) << what;
  ASSERT_EQ(a.cols(), b.cols()) << what;
  for (int i = 0; i < a.rows(); ++i) {
    for (int j = 0; j < a.cols(); ++j) {
      EXPECT_NEAR(a(i, j), b(i, j), tol * std::max(1.0, std::abs(b(i, j))))
          << what << " (" << i << "," << j << ")";
    }
  }
}

}  // namespace fgs::testing
