// A file for the fuzz targets whose parsers read a path: the input's bytes
// in an anonymous in-memory file (memfd), read through /proc/self/fd/N.

#ifndef FGS_FUZZ_FUZZ_FILE_H_
#define FGS_FUZZ_FUZZ_FILE_H_

#include <sys/mman.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

namespace fgs {

class FuzzFile {
 public:
  FuzzFile() : fd_(memfd_create("fgs_fuzz", 0)) {
    if (fd_ < 0) std::abort();
    path_ = "/proc/self/fd/" + std::to_string(fd_);
  }
  ~FuzzFile() { close(fd_); }
  // Replaces the contents; returns the path to open.
  const std::string& Write(const uint8_t* data, size_t size) {
    if (ftruncate(fd_, 0) != 0) std::abort();
    size_t done = 0;
    while (done < size) {
      const ssize_t n = pwrite(fd_, data + done, size - done, done);
      if (n <= 0) std::abort();
      done += static_cast<size_t>(n);
    }
    return path_;
  }

 private:
  int fd_;
  std::string path_;
};

}  // namespace fgs

#endif  // FGS_FUZZ_FUZZ_FILE_H_
