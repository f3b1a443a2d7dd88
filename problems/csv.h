// Line-level CSV reading shared by the log and trajectory readers: fields,
// numbers, and the checks that give every fault a file and line.

#ifndef FGS_PROBLEMS_CSV_H_
#define FGS_PROBLEMS_CSV_H_

#include <string>
#include <string_view>
#include <vector>

#include "problems/status.h"

namespace fgs {

// Splits a line at commas, trimming blanks around each field.
std::vector<std::string> SplitCsvLine(const std::string& line);
// The same into views of line (no allocation once fields has grown).
void SplitCsvFields(std::string_view line,
                    std::vector<std::string_view>* fields);

// Parses a finite decimal double that fills the whole field, correctly
// rounded (std::from_chars), so that shortest round-trip output reads back
// bit-identical. Hexadecimal, inf, nan and blanks are rejected; an
// underflow is a valid, if small, number; an overflow is not finite.
bool ParseFiniteDouble(std::string_view field, double* value);

// Reads a text file line by line, counting lines and rejecting binary data.
class LineReader {
 public:
  // Opens path; check status() before reading.
  explicit LineReader(const std::string& path);
  ~LineReader();
  LineReader(const LineReader&) = delete;
  LineReader& operator=(const LineReader&) = delete;
  const Status& status() const { return status_; }
  // The next line that is not blank; false at the end of the file or on a
  // fault (then status() says which).
  bool Next(std::string* line);
  // The same as a view, valid until the next call.
  bool Next(std::string_view* line);
  int line_number() const { return line_number_; }
  const std::string& path() const { return path_; }
  Status Error(const std::string& message) const {
    return Status::AtLine(path_, line_number_, message);
  }

 private:
  // Refills the buffer, keeping the unread bytes from begin_; false when
  // nothing more could be read.
  bool Fill();

  std::string path_;
  int fd_ = -1;
  std::vector<char> buffer_;
  size_t begin_ = 0, end_ = 0;  // unread bytes: buffer_[begin_, end_)
  bool eof_ = false;
  int line_number_ = 0;
  Status status_;
};

}  // namespace fgs

#endif  // FGS_PROBLEMS_CSV_H_
