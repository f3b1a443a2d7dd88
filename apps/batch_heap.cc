#include "apps/batch_heap.h"

#include <malloc.h>
#include <unistd.h>

#include <climits>
#include <cstdlib>
#include <cstring>
#include <fstream>

namespace fgs {
namespace {

constexpr char kTunable[] = "glibc.malloc.hugetlb=1";
// Set in the program executed again, so that it never executes again (a
// loader that drops GLIBC_TUNABLES would otherwise loop).
constexpr char kRestarted[] = "FGS_HUGE_PAGES_RESTARTED";

}  // namespace

std::string HugePageTunables(const char* tunables, const std::string& thp_modes,
                             bool restarted, bool off) {
  const std::string before = tunables != nullptr ? tunables : "";
  // Set already (by the user, or by the run that executed this one).
  if (off || restarted ||
      before.find("glibc.malloc.hugetlb") != std::string::npos) {
    return "";
  }
  // "[always]" gives them anyway, "[never]" not at all.
  if (thp_modes.find("[madvise]") == std::string::npos) return "";
  return before.empty() ? kTunable : before + ":" + kTunable;
}

namespace {

void RestartWithHugePages(char** argv) {
  const char* off = std::getenv("FGS_HUGE_PAGES");
  std::ifstream in("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string modes;
  std::getline(in, modes);
  const char* tunables = std::getenv("GLIBC_TUNABLES");
  const std::string before = tunables != nullptr ? tunables : "";
  const std::string now =
      HugePageTunables(tunables, modes, std::getenv(kRestarted) != nullptr,
                       off != nullptr && std::strcmp(off, "0") == 0);
  if (now.empty()) return;
  if (setenv("GLIBC_TUNABLES", now.c_str(), 1) != 0) return;
  setenv(kRestarted, "1", 1);
  execv("/proc/self/exe", argv);
  // Not executed (no /proc, say): run on as it is.
  unsetenv(kRestarted);
  if (tunables != nullptr) {
    setenv("GLIBC_TUNABLES", before.c_str(), 1);
  } else {
    unsetenv("GLIBC_TUNABLES");
  }
}

}  // namespace

void SetUpBatchHeap(char** argv) {
  RestartWithHugePages(argv);
  // (Set after the restart: executing again resets them.)
  mallopt(M_TRIM_THRESHOLD, INT_MAX);
  mallopt(M_MMAP_THRESHOLD, 32 * 1024 * 1024);  // glibc's largest
}

}  // namespace fgs
