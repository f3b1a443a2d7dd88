#include "apps/huge_pages.h"

#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>

namespace fgs {
namespace {

constexpr char kTunable[] = "glibc.malloc.hugetlb=1";
// Set in the program executed again, so that it never executes again (a
// loader that drops GLIBC_TUNABLES would otherwise loop).
constexpr char kRestarted[] = "FGS_HUGE_PAGES_RESTARTED";

// True if the kernel gives transparent huge pages only where madvise asks
// ("always" gives them anyway, "never" not at all).
bool HugePagesOnRequest() {
  std::ifstream in("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string modes;
  std::getline(in, modes);
  return modes.find("[madvise]") != std::string::npos;
}

}  // namespace

void RestartWithHugePages(char** argv) {
  const char* off = std::getenv("FGS_HUGE_PAGES");
  if (off != nullptr && std::strcmp(off, "0") == 0) return;
  const char* tunables = std::getenv("GLIBC_TUNABLES");
  const std::string before = tunables != nullptr ? tunables : "";
  // Set already (by the user, or by the run that executed this one).
  if (before.find("glibc.malloc.hugetlb") != std::string::npos) return;
  if (std::getenv(kRestarted) != nullptr || !HugePagesOnRequest()) return;
  const std::string now = before.empty() ? kTunable : before + ":" + kTunable;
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

}  // namespace fgs
