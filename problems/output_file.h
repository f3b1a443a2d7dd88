// Output files: written whole to a temporary file beside the target, then
// renamed over it, so that a reader never sees half a file and a run that
// dies leaves any earlier file of that name intact.

#ifndef FGS_PROBLEMS_OUTPUT_FILE_H_
#define FGS_PROBLEMS_OUTPUT_FILE_H_

#include <cstdio>
#include <string>

#include "problems/status.h"

namespace fgs {

Status WriteFileAtomically(const std::string& path,
                           const std::string& contents);

// The same for output made piece by piece: text appended to buffer() goes
// to the temporary file whenever it passes 1 MB (so a large file never sits
// whole in memory), and Commit() renames it over path. Without a
// successful Commit() the temporary file is removed and path is untouched.
class AtomicFileWriter {
 public:
  explicit AtomicFileWriter(const std::string& path);
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  // Append to this; call MaybeFlush() now and then.
  std::string& buffer() { return buffer_; }
  void MaybeFlush() {
    if (buffer_.size() >= kFlushSize) Flush();
  }
  Status Commit();

 private:
  static constexpr size_t kFlushSize = 1 << 20;
  void Flush();

  std::string path_, tmp_;
  std::FILE* file_ = nullptr;
  int error_ = 0;  // errno of the first failure
  bool committed_ = false;
  std::string buffer_;
};

// The shortest decimal form that reads back as the same double.
std::string FormatDouble(double value);
// Appends FormatDouble(value) to *out without a temporary string.
void AppendDouble(std::string* out, double value);

}  // namespace fgs

#endif  // FGS_PROBLEMS_OUTPUT_FILE_H_
