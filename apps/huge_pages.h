// Transparent huge pages for the heap of the batch programs.
//
// A calibration of 20 logs of 10^4 states touches over half a gigabyte of
// heap; with 4 KiB pages that is some 150 000 page faults, each a trip
// through the kernel (and, on a virtual machine, its host), and the threads
// of --threads=2 queue on the process's page-table lock. glibc's malloc asks
// for transparent huge pages when the tunable glibc.malloc.hugetlb=1 is set,
// but it reads its tunables only when the program starts. So a program that
// wants them calls RestartWithHugePages first thing in main: where the
// kernel gives huge pages on request (transparent_hugepage "[madvise]") and
// the tunable is not set yet, it adds it to GLIBC_TUNABLES and executes the
// same program again, with the same arguments and pid. Otherwise, or if
// that fails, it returns and the program runs as it is. FGS_HUGE_PAGES=0 in
// the environment turns it off (for valgrind, say). docs/performance.md has
// the figures.

#ifndef FGS_APPS_HUGE_PAGES_H_
#define FGS_APPS_HUGE_PAGES_H_

#include <string>

namespace fgs {

void RestartWithHugePages(char** argv);

// The decision, apart for tests: the GLIBC_TUNABLES to execute again with,
// or "" to run on as is. tunables: the current value (null: unset);
// thp_modes: the kernel's /sys/kernel/mm/transparent_hugepage/enabled line;
// restarted: this run was executed by RestartWithHugePages; off: the user
// set FGS_HUGE_PAGES=0.
std::string HugePageTunables(const char* tunables, const std::string& thp_modes,
                             bool restarted, bool off);

}  // namespace fgs

#endif  // FGS_APPS_HUGE_PAGES_H_
