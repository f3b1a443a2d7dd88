// Line-level CSV reading shared by the log and trajectory readers: fields,
// numbers, and the checks that give every fault a file and line.

#ifndef FGS_PROBLEMS_CSV_H_
#define FGS_PROBLEMS_CSV_H_

#include <fstream>
#include <string>
#include <vector>

#include "problems/status.h"

namespace fgs {

// Splits a line at commas, trimming blanks around each field.
std::vector<std::string> SplitCsvLine(const std::string& line);

// Parses a finite double that fills the whole field.
bool ParseFiniteDouble(const std::string& field, double* value);

// Reads a text file line by line, counting lines and rejecting binary data.
class LineReader {
 public:
  // Opens path; check status() before reading.
  explicit LineReader(const std::string& path);
  const Status& status() const { return status_; }
  // The next line that is not blank; false at the end of the file or on a
  // fault (then status() says which).
  bool Next(std::string* line);
  int line_number() const { return line_number_; }
  const std::string& path() const { return path_; }
  Status Error(const std::string& message) const {
    return Status::AtLine(path_, line_number_, message);
  }

 private:
  std::string path_;
  std::ifstream in_;
  int line_number_ = 0;
  Status status_;
};

}  // namespace fgs

#endif  // FGS_PROBLEMS_CSV_H_
