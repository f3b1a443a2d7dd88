// Output files are written atomically: the whole file goes to a temporary
// beside the target, which is then renamed over it. So a run killed with
// SIGKILL at any moment leaves an earlier file of that name either as it was
// or replaced by the complete new file, never partly written; and a write
// that fails leaves no temporary file behind.

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <iostream>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "gtest/gtest.h"
#include "problems/output_file.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using Clock = std::chrono::steady_clock;
using testing::FileExists;
using testing::ReadText;
using testing::RunProgram;
using testing::WriteText;

// cv + gnss at 100 Hz: over 1000 s, 100 000 rows and a 30 MB estimates file.
constexpr char kSetup[] =
    "state: cv\n"
    "motion: {q: 0.5}\n"
    "prior:\n"
    "  mean: [0, 0, 5, 2]\n"
    "  std: [2, 2, 1, 1]\n"
    "sensors:\n"
    "  gnss:\n"
    "    type: gnss_position\n"
    "    R: [[4.0, 0.5], [0.5, 3.0]]\n"
    "    rate: 100.0\n";

std::set<std::string> ListDir(const std::string& dir) {
  std::set<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    names.insert(entry.path().filename().string());
  }
  return names;
}

// A program of the build tree run with stdin, stdout and stderr on
// /dev/null.
class Child {
 public:
  Child(const std::string& program, const std::vector<std::string>& args) {
    std::vector<std::string> all = {testing::BinaryDir() + "/" + program};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (std::string& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    pid_ = fork();
    if (pid_ == 0) {
      const int null = open("/dev/null", O_RDWR);
      dup2(null, 0);
      dup2(null, 1);
      dup2(null, 2);
      execv(argv[0], argv.data());
      _exit(127);
    }
  }
  ~Child() {
    Kill();
    Wait();
  }
  bool Running() {
    if (!done_ && waitpid(pid_, &status_, WNOHANG) == pid_) done_ = true;
    return !done_;
  }
  // (An ended but unreaped child is a zombie: the signal does no harm.)
  void Kill() {
    if (!done_) kill(pid_, SIGKILL);
  }
  void Wait() {
    if (!done_) waitpid(pid_, &status_, 0);
    done_ = true;
  }
  bool Killed() const {
    return WIFSIGNALED(status_) && WTERMSIG(status_) == SIGKILL;
  }
  int ExitCode() const {
    return WIFEXITED(status_) ? WEXITSTATUS(status_) : -1;
  }

 private:
  pid_t pid_ = -1;
  int status_ = 0;
  bool done_ = false;
};

// Polls (every ms) until a file not in `known` appears in dir or the child
// ends; returns its name, or "" if none appeared while it ran.
std::string WaitForNewFile(const std::string& dir,
                           const std::set<std::string>& known, Child* child) {
  while (child->Running()) {
    for (const std::string& name : ListDir(dir)) {
      if (known.count(name) == 0) return name;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return "";
}

// The size of a file, or -1 if it does not exist.
int64_t FileSize(const std::string& path) {
  std::error_code error;
  const auto size = std::filesystem::file_size(path, error);
  return error ? -1 : static_cast<int64_t>(size);
}

TEST(AtomicOutput, SigkillWhileWritingLeavesTheEarlierFileOrTheCompleteNewOne) {
  const std::string dir = testing::MakeTempDir();
  const std::string setup = dir + "/setup.yaml";
  WriteText(setup, kSetup);
  // The big log, and a small one whose estimates are the earlier file.
  auto r =
      RunProgram("fgs_simulate", "--setup=" + setup +
                                     " --duration=1000 --seed=5 --log=" + dir +
                                     "/log.csv --truth=" + dir + "/truth.csv");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = RunProgram("fgs_simulate",
                 "--setup=" + setup + " --duration=0.1 --seed=6 --log=" + dir +
                     "/small_log.csv --truth=" + dir + "/small_truth.csv");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string out = dir + "/out.csv";
  r = RunProgram("fgs_smooth", "--setup=" + setup + " --log=" + dir +
                                   "/small_log.csv --out=" + out);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string earlier = ReadText(out);
  ASSERT_FALSE(earlier.empty());

  // The complete new file, and how long a run takes.
  const std::string reference_path = dir + "/reference.csv";
  const auto start = Clock::now();
  r = RunProgram("fgs_smooth", "--setup=" + setup + " --log=" + dir +
                                   "/log.csv --out=" + reference_path);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const double run_ms =
      std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  const std::string complete = ReadText(reference_path);
  ASSERT_GT(complete.size(), 10u << 20) << "the output should be large";
  std::filesystem::remove(reference_path);

  std::random_device device;
  const unsigned seed = device();
  std::mt19937 random(seed);
  SCOPED_TRACE("random seed " + std::to_string(seed));
  const std::vector<std::string> args = {
      "--setup=" + setup, "--log=" + dir + "/log.csv", "--out=" + out};
  int killed = 0, killed_while_writing = 0, replaced = 0;
  // Trial 0: at a random moment of the whole run (or just after it).
  // Trials 1-3: once the temporary holds a random fraction of the new file
  // (a fraction of 1: while it is flushed and renamed).
  constexpr int kTrials = 4;
  for (int trial = 0; trial < kTrials; ++trial) {
    const std::set<std::string> known = ListDir(dir);
    Child child("fgs_smooth", args);
    bool writing = false;
    double at;  // ms after the start, or a fraction of the file
    if (trial == 0) {
      at = std::uniform_real_distribution<double>(0.0, 1.2 * run_ms)(random);
      std::this_thread::sleep_for(
          std::chrono::microseconds(static_cast<int64_t>(1000 * at)));
    } else {
      at = std::uniform_real_distribution<double>(0.0, 1.0)(random);
      const std::string temporary = WaitForNewFile(dir, known, &child);
      const int64_t target = static_cast<int64_t>(at * complete.size());
      while (!temporary.empty() && child.Running()) {
        const int64_t size = FileSize(dir + "/" + temporary);
        if (size < 0 || size >= target) break;  // renamed, or far enough
        std::this_thread::yield();
      }
      writing = !temporary.empty() && FileExists(dir + "/" + temporary);
    }
    child.Kill();
    child.Wait();
    killed += child.Killed();
    killed_while_writing += child.Killed() && writing;

    const std::string now = ReadText(out);
    if (now != earlier) {
      ++replaced;
      EXPECT_EQ(now.size(), complete.size())
          << "trial " << trial << " (at " << at
          << "): the file is neither the earlier one nor complete";
      EXPECT_TRUE(now == complete) << "trial " << trial;
      WriteText(out, earlier);  // for the next trial
    }
    // A killed run cannot remove its temporary: it may stay, beside the
    // target; nothing else may appear.
    for (const std::string& name : ListDir(dir)) {
      if (known.count(name) > 0) continue;
      EXPECT_EQ(name.rfind("out.csv", 0), 0u) << name;
      std::filesystem::remove(dir + "/" + name);
    }
  }
  std::cout << "[ stats    ] a run takes " << run_ms << " ms; killed " << killed
            << " of " << kTrials << " runs, " << killed_while_writing
            << " while writing; " << replaced
            << " replaced by the complete file\n";
  std::filesystem::remove_all(dir);
}

TEST(AtomicOutput, FailedRenameRemovesTheTemporary) {
  // The target is a directory: the temporary is written, the rename fails.
  const std::string dir = testing::MakeTempDir();
  std::filesystem::create_directory(dir + "/target");
  const Status s = WriteFileAtomically(dir + "/target", "t,x1\n0,1\n");
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find(dir + "/target: cannot write"), std::string::npos)
      << s.message();
  EXPECT_EQ(ListDir(dir), std::set<std::string>{"target"});
  EXPECT_TRUE(std::filesystem::is_empty(dir + "/target"));
  std::filesystem::remove_all(dir);
}

TEST(AtomicOutput, AnUnwritableSecondOutputFailsBeforeTheFirstIsWritten) {
  const std::string dir = testing::MakeTempDir();
  const std::string setup = dir + "/setup.yaml";
  WriteText(setup, kSetup);
  auto r =
      RunProgram("fgs_simulate", "--setup=" + setup +
                                     " --duration=1 --seed=1 --log=" + dir +
                                     "/log.csv --truth=" + dir + "/truth.csv");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::set<std::string> before = ListDir(dir);
  r = RunProgram("fgs_smooth", "--setup=" + setup + " --log=" + dir +
                                   "/log.csv --out=" + dir +
                                   "/out.csv --biases_out=" + dir +
                                   "/missing/biases.csv");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("missing/biases.csv: --biases_out: the folder"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(ListDir(dir), before) << "no out.csv, no temporary";
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace fgs
