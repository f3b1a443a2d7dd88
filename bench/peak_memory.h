// The process's resident set, for benchmarks that report a phase's peak
// memory: VmRSS and VmHWM from /proc/self/status, and resetting the peak.

#ifndef FGS_BENCH_PEAK_MEMORY_H_
#define FGS_BENCH_PEAK_MEMORY_H_

#include <malloc.h>

#include <fstream>
#include <sstream>
#include <string>

namespace fgs {

// A field of /proc/self/status in kB (VmRSS, VmHWM), or -1.
inline double StatusKb(const std::string& field) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.compare(0, field.size() + 1, field + ":") == 0) {
      std::istringstream s(line.substr(field.size() + 1));
      double kb = -1.0;
      s >> kb;
      return kb;
    }
  }
  return -1.0;
}

// Returns freed heap to the system (glibc keeps it), so that the resident
// set is what is still held, and resets the peak (VmHWM) to it (Linux >=
// 4.0). Returns the resident set in kB.
inline double ResetPeak() {
  malloc_trim(0);
  std::ofstream out("/proc/self/clear_refs");
  out << "5";
  out.close();
  return StatusKb("VmRSS");
}

}  // namespace fgs

#endif  // FGS_BENCH_PEAK_MEMORY_H_
