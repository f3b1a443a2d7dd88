// Every example in README.md runs as written, from a clone, and prints what
// the README says it prints.
//
// A fenced block whose lines start with "$ " is a shell session: each "$ "
// line (with its "    " continuation lines after a trailing "\") is a
// command, and the lines up to the next command are its output. The block
// runs as one bash script (so `out=$(mktemp -d)` carries to the next
// command) in a fresh directory that holds links to the clone's data/ and
// tools/ and to the build tree as build/, as a user's clone would. Each
// command must exit 0. Its output must match the README line by line: the
// words exactly, the numbers to 1e-3 relative (so the README cannot go
// stale), except on latency lines, which are timings, and a "..." line ends
// the comparison for that command. (The sanitizer build checks the exit
// codes only.) tools/update_readme_examples.py writes the outputs back.

#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "tests/test_util.h"

namespace fgs::testing {
namespace {

struct Command {
  int line = 0;                       // README line of its "$ "
  std::string text;                   // the command, continuation lines joined
  std::vector<std::string> expected;  // its output as the README shows it
};

std::vector<std::vector<Command>> ReadSessions(const std::string& readme) {
  std::vector<std::vector<Command>> sessions;
  std::istringstream in(readme);
  std::string line;
  bool in_fence = false, continued = false;
  std::vector<Command> block;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.rfind("```", 0) == 0) {
      if (in_fence && !block.empty()) sessions.push_back(block);
      block.clear();
      in_fence = !in_fence;
      continued = false;
      continue;
    }
    if (!in_fence) continue;
    if (continued) {
      block.back().text += "\n" + line;
    } else if (line.rfind("$ ", 0) == 0) {
      block.push_back({number, line.substr(2), {}});
    } else if (!block.empty()) {
      block.back().expected.push_back(line);
      continue;
    } else {
      continue;
    }
    continued = !line.empty() && line.back() == '\\';
  }
  return sessions;
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// The words of a line must agree exactly and its numbers to 1e-3; on a
// latency line only the words (timings).
bool SameLine(const std::string& expected, const std::string& actual) {
  const bool timing = expected.find("latency") != std::string::npos;
  return SameWordsAndNumbers(expected, actual, timing ? -1.0 : 1e-3);
}

TEST(ReadmeExamples, ThereAreExamplesToRun) {
  const auto sessions = ReadSessions(ReadText(SourceDir() + "/README.md"));
  int commands = 0;
  for (const auto& s : sessions) commands += static_cast<int>(s.size());
  // The radar, window, gating and Plaza2 examples at least.
  EXPECT_GE(sessions.size(), 4u);
  EXPECT_GE(commands, 10);
}

TEST(ReadmeExamples, EveryCommandRunsAsWrittenAndPrintsWhatTheReadmeShows) {
  const auto sessions = ReadSessions(ReadText(SourceDir() + "/README.md"));
  for (const auto& session : sessions) {
    const std::string dir = MakeTempDir();
    // A clone's layout: data/, tools/ and the build tree as build/. Debian's
    // python3 first: the tools need its numpy and matplotlib.
    std::string script = "set -u\ncd " + dir + "\nln -s " + SourceDir() +
                         "/data data\nln -s " + SourceDir() +
                         "/tools tools\nln -s " + BinaryDir() +
                         " build\nexport PATH=/usr/bin:$PATH\n";
    for (std::size_t i = 0; i < session.size(); ++i) {
      script += "echo '@@command " + std::to_string(i) + "'\n" +
                session[i].text + "\necho \"@@status $?\"\n";
    }
    WriteText(dir + "/session.sh", script);
    const RunResult run = RunShell("bash " + dir + "/session.sh");
    // Split the output at the markers.
    std::vector<std::vector<std::string>> outputs(session.size());
    std::vector<int> status(session.size(), -1);
    int current = -1;
    for (const std::string& line : Lines(run.out)) {
      if (line.rfind("@@command ", 0) == 0) {
        current = std::atoi(line.c_str() + 10);
      } else if (line.rfind("@@status ", 0) == 0 && current >= 0) {
        status[current] = std::atoi(line.c_str() + 9);
      } else if (current >= 0) {
        outputs[current].push_back(line);
      }
    }
    for (std::size_t i = 0; i < session.size(); ++i) {
      const Command& c = session[i];
      SCOPED_TRACE("README.md:" + std::to_string(c.line) + ": " + c.text);
      EXPECT_EQ(status[i], 0) << "stderr of the session:\n" << run.err;
#ifdef FGS_SANITIZED
      continue;  // an -O1 build may take other iteration counts: exit codes
#endif
      const auto& actual = outputs[i];
      for (std::size_t k = 0; k < c.expected.size(); ++k) {
        if (c.expected[k] == "...") break;
        ASSERT_LT(k, actual.size())
            << "the README shows more output than the command prints: "
            << c.expected[k];
        EXPECT_TRUE(SameLine(c.expected[k], actual[k]))
            << "README: " << c.expected[k] << "\nactual: " << actual[k];
      }
      if (c.expected.empty() || c.expected.back() != "...") {
        EXPECT_EQ(actual.size(), c.expected.size())
            << "the command prints lines the README does not show";
      }
    }
  }
}

}  // namespace
}  // namespace fgs::testing
