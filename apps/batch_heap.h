// The heap of the batch programs (fgs_smooth, fgs_calibrate): fresh memory
// is what their runs pay for beyond the arithmetic.
//
// A calibration of many logs touches a lot of fresh heap. Each fresh page
// is a page fault, which on a virtual machine (whose host may also take
// back the memory a process frees) is dear, and the threads of --threads=2
// queue on the process's page table. Two settings cut that (the figures:
// docs/performance.md, "Fresh memory"):
// - Huge pages. glibc's malloc asks for transparent huge pages when the
//   tunable glibc.malloc.hugetlb=1 is set, but it reads its tunables only
//   when the program starts. So where the kernel gives huge pages on
//   request (transparent_hugepage "[madvise]") and the tunable is not set
//   yet, the program adds it to GLIBC_TUNABLES and executes itself again,
//   with the same arguments and pid. If that fails it runs on as it is.
// - Freed memory kept. glibc hands freed memory back to the kernel beyond
//   a small threshold, and a later allocation faults it in again. A batch
//   run peaks once and then ends, so the programs keep it: no trimming,
//   and blocks up to 32 MB from the heap rather than from mmap.
// FGS_HUGE_PAGES=0 in the environment leaves out the first (for valgrind,
// say). Neither changes a result (tests/batch_heap_test.cc).

#ifndef FGS_APPS_BATCH_HEAP_H_
#define FGS_APPS_BATCH_HEAP_H_

#include <string>

namespace fgs {

// First thing in main.
void SetUpBatchHeap(char** argv);

// The huge-page decision, apart for tests: the GLIBC_TUNABLES to execute
// again with, or "" to run on as is. tunables: the current value (null:
// unset); thp_modes: the kernel's /sys/kernel/mm/transparent_hugepage/
// enabled line; restarted: this run was executed by SetUpBatchHeap; off:
// the user set FGS_HUGE_PAGES=0.
std::string HugePageTunables(const char* tunables, const std::string& thp_modes,
                             bool restarted, bool off);

}  // namespace fgs

#endif  // FGS_APPS_BATCH_HEAP_H_
