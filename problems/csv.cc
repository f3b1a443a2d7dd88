#include "problems/csv.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>

namespace fgs {
namespace {

std::string Trim(const std::string& s) {
  size_t b = 0;
  size_t e = s.size();
  while (b < e && (s[b] == ' ' || s[b] == '\t' || s[b] == '\r')) ++b;
  while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r')) {
    --e;
  }
  return s.substr(b, e - b);
}

}  // namespace

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> fields;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    if (comma == std::string::npos) {
      fields.push_back(Trim(line.substr(start)));
      break;
    }
    fields.push_back(Trim(line.substr(start, comma - start)));
    start = comma + 1;
  }
  return fields;
}

bool ParseFiniteDouble(const std::string& field, double* value) {
  if (field.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(field.c_str(), &end);
  if (end != field.c_str() + field.size() || errno == ERANGE) return false;
  if (!std::isfinite(v)) return false;
  *value = v;
  return true;
}

LineReader::LineReader(const std::string& path) : path_(path), in_(path, std::ios::binary) {
  if (!in_) status_ = Status::AtLine(path, 0, "cannot open the file");
}

bool LineReader::Next(std::string* line) {
  if (!status_.ok()) return false;
  while (std::getline(in_, *line)) {
    ++line_number_;
    if (line->find('\0') != std::string::npos) {
      status_ = Error("not a text file (it contains NUL bytes)");
      return false;
    }
    if (line->size() > (1 << 16)) {
      status_ = Error("line is longer than 65536 characters");
      return false;
    }
    if (line_number_ == 1 && line->size() >= 3 &&
        line->compare(0, 3, "\xEF\xBB\xBF") == 0) {
      line->erase(0, 3);  // UTF-8 byte-order mark
    }
    if (line->find_first_not_of(" \t\r") == std::string::npos) continue;
    return true;
  }
  if (in_.bad()) status_ = Error("read error");
  return false;
}

}  // namespace fgs
