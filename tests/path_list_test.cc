// Lists of files (problems/path_list.h): comma lists and @list files, their
// comments, blank lines and relative paths, every error with its file and
// line; and fgs_calibrate with an @list, which must calibrate exactly as
// with the comma list.

#include "problems/path_list.h"

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using testing::FileExists;
using testing::MakeTempDir;
using testing::ReadText;
using testing::RunProgram;
using testing::RunShell;
using testing::WriteText;

// A folder with empty files a.csv, b.csv, c.csv and a subfolder logs/ with
// d.csv.
std::string Folder() {
  const std::string dir = MakeTempDir();
  for (const char* name : {"a.csv", "b.csv", "c.csv"}) {
    WriteText(dir + "/" + name, "t,sensor,y1\n");
  }
  RunShell("mkdir -p '" + dir + "/logs'");
  WriteText(dir + "/logs/d.csv", "t,sensor,y1\n");
  return dir;
}

Status Expand(const std::string& value, PathList* list) {
  return ExpandPathList("logs", value, list);
}

TEST(PathList, EmptyValueIsAnEmptyList) {
  PathList list;
  ASSERT_TRUE(Expand("", &list).ok());
  EXPECT_EQ(list.size(), 0u);
}

TEST(PathList, CommaListIsTakenAsGiven) {
  const std::string d = Folder();
  PathList list;
  const Status s = Expand(d + "/a.csv," + d + "/b.csv", &list);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(list.paths, (std::vector<std::string>{d + "/a.csv", d + "/b.csv"}));
  EXPECT_EQ(list.Where(1), "--logs item 2");
  std::vector<std::string> paths;
  ASSERT_TRUE(ExpandPathList(d + "/b.csv", &paths).ok());
  EXPECT_EQ(paths, (std::vector<std::string>{d + "/b.csv"}));
}

TEST(PathList, ListFileSkipsBlankLinesAndCommentsAndTrims) {
  const std::string d = Folder();
  WriteText(d + "/list.txt",
            "# training logs\n"
            "\n"
            "  a.csv  \n"
            "\t# b.csv is left out\n"
            "   \n"
            "c.csv\r\n"
            "logs/d.csv");  // no newline at the end
  PathList list;
  const Status s = Expand("@" + d + "/list.txt", &list);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(list.paths, (std::vector<std::string>{d + "/a.csv", d + "/c.csv",
                                                  d + "/logs/d.csv"}));
  EXPECT_EQ(list.lines, (std::vector<int>{3, 6, 7}));
  EXPECT_EQ(list.Where(1), d + "/list.txt:6");
  EXPECT_EQ(list.ListFiles(), "@" + d + "/list.txt");
}

TEST(PathList, ByteOrderMarkIsSkipped) {
  const std::string d = Folder();
  WriteText(d + "/list.txt",
            "\xEF\xBB\xBF"
            "a.csv\n");
  PathList list;
  const Status s = Expand("@" + d + "/list.txt", &list);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(list.paths, (std::vector<std::string>{d + "/a.csv"}));
}

TEST(PathList, RelativePathsAreRelativeToTheListFilesFolder) {
  const std::string d = Folder();
  // A list in logs/ names ../a.csv, d.csv beside it, and an absolute path.
  WriteText(d + "/logs/list.txt", "../a.csv\nd.csv\n" + d + "/b.csv\n");
  // From another working directory, with the list named relatively.
  const std::string cwd = std::filesystem::current_path().string();
  std::filesystem::current_path(d);
  PathList list;
  const Status s = Expand("@logs/list.txt", &list);
  std::filesystem::current_path(cwd);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(list.paths, (std::vector<std::string>{"logs/../a.csv", "logs/d.csv",
                                                  d + "/b.csv"}));
  // A list in the working directory: its paths as written.
  std::filesystem::current_path(d);
  WriteText("here.txt", "a.csv\n");
  const Status t = Expand("@here.txt", &list);
  std::filesystem::current_path(cwd);
  ASSERT_TRUE(t.ok()) << t.message();
  EXPECT_EQ(list.paths, (std::vector<std::string>{"a.csv"}));
}

TEST(PathList, ListFilesAndCommaItemsMix) {
  const std::string d = Folder();
  WriteText(d + "/one.txt", "a.csv\n");
  WriteText(d + "/two.txt", "b.csv\n");
  PathList list;
  const Status s =
      Expand("@" + d + "/one.txt,@" + d + "/two.txt," + d + "/c.csv", &list);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(list.paths, (std::vector<std::string>{d + "/a.csv", d + "/b.csv",
                                                  d + "/c.csv"}));
  EXPECT_EQ(list.Where(1), d + "/two.txt:1");
  EXPECT_EQ(list.Where(2), "--logs item 3");
  EXPECT_EQ(list.ListFiles(), "@" + d + "/one.txt, @" + d + "/two.txt");
}

TEST(PathList, MissingListFileIsAnErrorNamingIt) {
  const std::string d = Folder();
  PathList list;
  const Status s = Expand("@" + d + "/nope.txt", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), d + "/nope.txt: cannot open the list file of --logs: "
                             "No such file or directory");
}

TEST(PathList, ListFileThatIsAFolderIsAnError) {
  const std::string d = Folder();
  PathList list;
  const Status s = Expand("@" + d + "/logs", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), d + "/logs: the list file of --logs is a directory");
}

TEST(PathList, ListedFileThatDoesNotExistNamesTheListAndLine) {
  const std::string d = Folder();
  WriteText(d + "/list.txt", "a.csv\n# comment\nmissing.csv\n");
  PathList list;
  const Status s = Expand("@" + d + "/list.txt", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), d +
                             "/list.txt:3: the listed file 'missing.csv' "
                             "does not exist (looked for " +
                             d + "/missing.csv)");
}

TEST(PathList, ListedFolderIsAnError) {
  const std::string d = Folder();
  WriteText(d + "/list.txt", "a.csv\nlogs\n");
  PathList list;
  const Status s = Expand("@" + d + "/list.txt", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find(d + "/list.txt:2: the listed file 'logs' is a "
                                 "directory, not a file"),
            std::string::npos)
      << s.message();
}

TEST(PathList, ListFilesDoNotNest) {
  const std::string d = Folder();
  WriteText(d + "/inner.txt", "a.csv\n");
  WriteText(d + "/list.txt", "@inner.txt\n");
  PathList list;
  const Status s = Expand("@" + d + "/list.txt", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message().rfind(d + "/list.txt:1: ", 0), 0u) << s.message();
  EXPECT_NE(s.message().find("cannot name another list file"),
            std::string::npos)
      << s.message();
}

TEST(PathList, MissingCommaItemNamesTheFile) {
  const std::string d = Folder();
  PathList list;
  const Status s = Expand(d + "/a.csv," + d + "/gone.csv", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), d + "/gone.csv: cannot open the file: it does not "
                             "exist (--logs item 2)");
}

TEST(PathList, DuplicateInAListFileNamesBothLines) {
  const std::string d = Folder();
  // The same file, written two ways.
  WriteText(d + "/list.txt", "a.csv\nb.csv\n\n./a.csv\n");
  PathList list;
  const Status s = Expand("@" + d + "/list.txt", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), d + "/list.txt:4: '" + d +
                             "/./a.csv' is named twice in --logs (also at "
                             "line 1)");
}

TEST(PathList, DuplicateAcrossListsAndItemsNamesBothPlaces) {
  const std::string d = Folder();
  WriteText(d + "/list.txt", "b.csv\na.csv\n");
  PathList list;
  Status s = Expand(d + "/a.csv,@" + d + "/list.txt", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), d + "/list.txt:2: '" + d +
                             "/a.csv' is named twice in --logs (also at "
                             "--logs item 1)");
  s = Expand(d + "/c.csv," + d + "/c.csv", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), "--logs item 2: '" + d +
                             "/c.csv' is named twice in --logs (also at "
                             "--logs item 1)");
}

TEST(PathList, ListOfOnlyCommentsIsAnError) {
  const std::string d = Folder();
  WriteText(d + "/list.txt", "# nothing yet\n\n   \n");
  PathList list;
  Status s = Expand("@" + d + "/list.txt", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), d + "/list.txt: the list file of --logs names no "
                             "files (only blank lines and comments)");
  WriteText(d + "/empty.txt", "");
  s = Expand("@" + d + "/empty.txt", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("empty.txt: the list file of --logs names no"),
            std::string::npos)
      << s.message();
}

TEST(PathList, BareAtAndEmptyItemsAreErrors) {
  const std::string d = Folder();
  PathList list;
  Status s = Expand("@", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("'@' must be followed by a list file's name"),
            std::string::npos)
      << s.message();
  s = Expand(d + "/a.csv,," + d + "/b.csv", &list);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("--logs has an empty file name"),
            std::string::npos)
      << s.message();
}

TEST(PathList, UnequalLengthsNameBothCountsAndTheLineWithoutPartner) {
  const std::string d = Folder();
  WriteText(d + "/logs.txt", "a.csv\nb.csv\n# the third\nc.csv\n");
  WriteText(d + "/truths.txt", "a.csv\nb.csv\n");
  PathList logs, truths;
  Status s = ExpandPairedPathLists("logs", "@" + d + "/logs.txt", "truths",
                                   "@" + d + "/truths.txt", &logs, &truths);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), d + "/logs.txt:4: --truths names 2 file(s) (@" + d +
                             "/truths.txt) but --logs names 3 (@" + d +
                             "/logs.txt): give one --truths file per --logs "
                             "file, in the same order ('" +
                             d + "/c.csv' has none)");
  // More truths than logs: the first truth without a log.
  s = ExpandPairedPathLists("logs", d + "/a.csv", "truths",
                            "@" + d + "/truths.txt", &logs, &truths);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message().rfind(d +
                                  "/truths.txt:2: --truths names 2 file(s)"
                                  " (@" +
                                  d + "/truths.txt) but --logs names 1:",
                              0),
            0u)
      << s.message();
  // Comma lists: the message fgs_calibrate always gave.
  s = ExpandPairedPathLists("logs", d + "/a.csv," + d + "/b.csv", "truths",
                            d + "/c.csv", &logs, &truths);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message().rfind("--truths names 1 file(s) but --logs names 2", 0),
            0u)
      << s.message();
}

TEST(PathList, PairedListsReportACountMismatchBeforeADuplicate) {
  const std::string d = Folder();
  PathList logs, truths;
  Status s = ExpandPairedPathLists("logs", d + "/a.csv," + d + "/a.csv",
                                   "truths", d + "/b.csv", &logs, &truths);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("--truths names 1 file(s) but --logs names 2"),
            std::string::npos)
      << s.message();
  s = ExpandPairedPathLists("logs", d + "/a.csv," + d + "/b.csv", "truths",
                            d + "/c.csv," + d + "/c.csv", &logs, &truths);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("is named twice in --truths"), std::string::npos)
      << s.message();
  // Without truths: fine.
  s = ExpandPairedPathLists("logs", d + "/a.csv," + d + "/b.csv", "truths", "",
                            &logs, &truths);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(logs.size(), 2u);
  EXPECT_EQ(truths.size(), 0u);
}

// --- fgs_calibrate ---------------------------------------------------------

// Two simulated logs of the radar example (its gnss offset is calibrated),
// with truths, in dir/logs.
void SimulateTwo(const std::string& dir) {
  RunShell("mkdir -p '" + dir + "/logs'");
  for (int seed : {1, 2}) {
    const std::string k = std::to_string(seed);
    const auto r = RunProgram(
        "fgs_simulate", "--setup=" + testing::SourceDir() +
                            "/data/radar/setup.yaml --duration=30 --seed=" + k +
                            " --log=" + dir + "/logs/run" + k +
                            ".csv --truth=" + dir + "/logs/truth" + k + ".csv");
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
}

TEST(FgsCalibrateLists, ListFileCalibratesExactlyAsTheCommaList) {
  const std::string d = MakeTempDir();
  SimulateTwo(d);
  const std::string setup = testing::SourceDir() + "/data/radar/setup.yaml";
  const std::string l = d + "/logs/";
  auto r = RunProgram("fgs_calibrate",
                      "--setup=" + setup + " --logs=" + l + "run1.csv," + l +
                          "run2.csv --truths=" + l + "truth1.csv," + l +
                          "truth2.csv --out=" + d + "/comma.yaml --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // The lists beside the logs, relative paths, run from another folder.
  WriteText(l + "logs.txt", "# two runs\nrun1.csv\n\nrun2.csv\n");
  WriteText(l + "truths.txt", "truth1.csv\n  truth2.csv\n");
  r = RunShell("cd / && " + testing::BinaryDir() + "/fgs_calibrate --setup=" +
               setup + " --logs=@" + l + "logs.txt --truths=@" + l +
               "truths.txt --out=" + d + "/list.yaml --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(ReadText(d + "/list.yaml"), ReadText(d + "/comma.yaml"));
  EXPECT_NE(r.out.find("calibrated from 2 log(s)"), std::string::npos) << r.out;
  // And without truths.
  r = RunProgram("fgs_calibrate", "--setup=" + setup + " --logs=" + l +
                                      "run1.csv," + l + "run2.csv --out=" + d +
                                      "/comma_nt.yaml --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = RunProgram("fgs_calibrate", "--setup=" + setup + " --logs=@" + l +
                                      "logs.txt --out=" + d +
                                      "/list_nt.yaml --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(ReadText(d + "/list_nt.yaml"), ReadText(d + "/comma_nt.yaml"));
}

TEST(FgsCalibrateLists, ListErrorsAreOneLineNamingTheListAndLine) {
  const std::string d = MakeTempDir();
  SimulateTwo(d);
  const std::string setup = testing::SourceDir() + "/data/radar/setup.yaml";
  const std::string l = d + "/logs/";
  const std::string out = d + "/cal.yaml";
  struct Case {
    std::string logs, truths, expected;
  };
  WriteText(l + "missing.txt", "run1.csv\nrun3.csv\n");
  WriteText(l + "twice.txt", "run1.csv\nrun2.csv\nrun1.csv\n");
  WriteText(l + "one.txt", "truth1.csv\n");
  WriteText(l + "none.txt", "# to do\n");
  WriteText(l + "logs.txt", "run1.csv\nrun2.csv\n");
  const std::vector<Case> cases = {
      {"@" + l + "nope.txt", "", l + "nope.txt: cannot open the list file"},
      {"@" + l + "missing.txt", "",
       l + "missing.txt:2: the listed file 'run3.csv' does not exist"},
      {"@" + l + "twice.txt", "",
       l + "twice.txt:3: '" + l +
           "run1.csv' is named twice in --logs (also "
           "at line 1)"},
      {"@" + l + "logs.txt", "@" + l + "one.txt",
       l + "logs.txt:2: --truths names 1 file(s) (@" + l +
           "one.txt) but --logs names 2 (@" + l + "logs.txt)"},
      {"@" + l + "none.txt", "",
       l + "none.txt: the list file of --logs "
           "names no files"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.logs + " " + c.truths);
    const auto r = RunProgram(
        "fgs_calibrate", "--setup=" + setup + " --logs=" + c.logs +
                             (c.truths.empty() ? "" : " --truths=" + c.truths) +
                             " --out=" + out);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_EQ(r.err.rfind("fgs_calibrate: error: " + c.expected, 0), 0u)
        << r.err;
    EXPECT_FALSE(FileExists(out));
  }
}

}  // namespace
}  // namespace fgs
