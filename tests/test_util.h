// Helpers shared by the tests: paths, temporary files, running programs.

#ifndef FGS_TESTS_TEST_UTIL_H_
#define FGS_TESTS_TEST_UTIL_H_

#include <string>

#include "Eigen/Core"

namespace fgs::testing {

// tests/data in the source tree: copies of the public checks (linear_rts/,
// hard/, compare_estimates.py), checked by scripts/check_copies.sh.
std::string TestDataDir();
// The source tree (data/ holds the example scenarios).
std::string SourceDir();
// The build tree (the programs).
std::string BinaryDir();

// A fresh empty directory for one test.
std::string MakeTempDir();
// Writes text to a file.
void WriteText(const std::string& path, const std::string& text);
std::string ReadText(const std::string& path);
bool FileExists(const std::string& path);

struct RunResult {
  int exit_code = -1;
  std::string out;  // stdout
  std::string err;  // stderr
};
// Runs one of the project's programs (by name, from the build tree) with
// arguments given as one shell-quoted string.
RunResult RunProgram(const std::string& program, const std::string& args);
// Runs a shell command line (stdin from /dev/null).
RunResult RunShell(const std::string& command);

// True if the two lines have the same words, and their numbers agree to
// rel_tol relative (a negative rel_tol: any numbers). For outputs that a
// document quotes.
bool SameWordsAndNumbers(const std::string& expected, const std::string& actual,
                         double rel_tol);

// |a - b| <= tol max(1, |b|), entry by entry (same sizes); `what` names the
// comparison in failures.
void ExpectNear(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, double tol,
                const std::string& what);

}  // namespace fgs::testing

#endif  // FGS_TESTS_TEST_UTIL_H_
