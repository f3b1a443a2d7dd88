// Transparent huge pages for the heap of the batch programs.
//
// A calibration of 20 logs of 10^4 states touches about 1 GB of heap, and
// with 4 KiB pages that is 270 000 page faults: 1.3 s of kernel time on the
// 2-core machine, and the two threads of --threads=2 queue on the process's
// page-table lock. glibc's malloc asks for transparent huge pages when the
// tunable glibc.malloc.hugetlb=1 is set, but it reads its tunables only when
// the program starts. So a program that wants them calls
// RestartWithHugePages first thing in main: where the kernel gives huge
// pages on request (transparent_hugepage "[madvise]") and the tunable is not
// set yet, it sets it and executes the same program again, with the same
// arguments and pid. Otherwise, or if that fails, it returns and the
// program runs as it is. FGS_HUGE_PAGES=0 in the environment turns it off
// (for valgrind, say). docs/performance.md has the figures.

#ifndef FGS_APPS_HUGE_PAGES_H_
#define FGS_APPS_HUGE_PAGES_H_

namespace fgs {

void RestartWithHugePages(char** argv);

}  // namespace fgs

#endif  // FGS_APPS_HUGE_PAGES_H_
