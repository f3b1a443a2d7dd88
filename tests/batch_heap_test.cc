// The batch programs' heap (apps/batch_heap.h): when they restart with huge
// pages, what the restart keeps, and that the answer is the same.

#include "apps/batch_heap.h"

#include <string>

#include "gtest/gtest.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

constexpr char kMadvise[] = "always [madvise] never";

TEST(HugePageTunables, AddedToTheUsersOwnTunables) {
  EXPECT_EQ(HugePageTunables(nullptr, kMadvise, false, false),
            "glibc.malloc.hugetlb=1");
  EXPECT_EQ(HugePageTunables("", kMadvise, false, false),
            "glibc.malloc.hugetlb=1");
  EXPECT_EQ(HugePageTunables("glibc.malloc.check=3", kMadvise, false, false),
            "glibc.malloc.check=3:glibc.malloc.hugetlb=1");
}

TEST(HugePageTunables, NoRestartWhereItWouldGainNothingOrLoop) {
  // The user's own choice, and the kernel's modes that need no request.
  EXPECT_EQ(HugePageTunables("glibc.malloc.hugetlb=0", kMadvise, false, false),
            "");
  EXPECT_EQ(HugePageTunables(nullptr, "[always] madvise never", false, false),
            "");
  EXPECT_EQ(HugePageTunables(nullptr, "always madvise [never]", false, false),
            "");
  EXPECT_EQ(HugePageTunables(nullptr, "", false, false), "");  // no THP
  // Executed again already (even if the loader dropped the tunable), or
  // turned off.
  EXPECT_EQ(HugePageTunables(nullptr, kMadvise, true, false), "");
  EXPECT_EQ(HugePageTunables(nullptr, kMadvise, false, true), "");
}

// The program executed again gets the same arguments (a path with a space
// among them) and writes the same bytes as one that is not.
TEST(HugePages, RestartedProgramWritesWhatTheOtherWrites) {
  const std::string dir = testing::MakeTempDir() + "/with space";
  ASSERT_EQ(testing::RunShell("mkdir -p '" + dir + "'").exit_code, 0);
  const std::string data = testing::SourceDir() + "/data/radar";
  for (const char* env : {"FGS_HUGE_PAGES=0", "FGS_HUGE_PAGES=1"}) {
    const std::string out = "'" + dir + "/" + env + ".csv'";
    const testing::RunResult r = testing::RunShell(
        std::string("env ") + env + " " + testing::BinaryDir() +
        "/fgs_smooth --setup=" + data + "/setup.yaml --log=" + data +
        "/log.csv --out=" + out + " --quiet");
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  const std::string a = testing::ReadText(dir + "/FGS_HUGE_PAGES=0.csv");
  EXPECT_FALSE(a.empty());
  EXPECT_EQ(a, testing::ReadText(dir + "/FGS_HUGE_PAGES=1.csv"));
}

}  // namespace
}  // namespace fgs
