#include "problems/csv.h"

#include <sys/stat.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>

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
  // Decimal numbers only: strtod would also take hexadecimal ("0x1p3"),
  // "inf", "nan" and leading blanks.
  for (const char c : field) {
    if (!((c >= '0' && c <= '9') || c == '.' || c == '-' || c == '+' ||
          c == 'e' || c == 'E')) {
      return false;
    }
  }
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(field.c_str(), &end);
  if (end != field.c_str() + field.size()) return false;
  // Overflow gives +-inf, rejected here; underflow (ERANGE with a tiny or
  // zero result) is a valid, if small, number.
  if (!std::isfinite(v)) return false;
  *value = v;
  return true;
}

LineReader::LineReader(const std::string& path)
    : path_(path), in_(path, std::ios::binary) {
  struct stat st;
  if (stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) {
    status_ = Status::AtLine(path, 0, "cannot read: it is a directory");
  } else if (!in_) {
    status_ = Status::AtLine(
        path, 0, std::string("cannot open the file: ") + std::strerror(errno));
  }
}

bool LineReader::Next(std::string* line) {
  if (!status_.ok()) return false;
  constexpr size_t kMaxLine = 1 << 16;
  std::streambuf* buffer = in_.rdbuf();
  using Traits = std::streambuf::traits_type;
  while (true) {
    // Read one line by hand, so that a file without newlines (or
    // /dev/zero) never makes it grow without bound.
    if (Traits::eq_int_type(buffer->sgetc(), Traits::eof())) return false;
    ++line_number_;
    line->clear();
    for (Traits::int_type c = buffer->sbumpc();
         !Traits::eq_int_type(c, Traits::eof()) && c != '\n';
         c = buffer->sbumpc()) {
      if (c == '\0') {
        status_ = Error("not a text file (it contains NUL bytes)");
        return false;
      }
      if (line->size() >= kMaxLine) {
        status_ = Error("line is longer than 65536 characters");
        return false;
      }
      line->push_back(Traits::to_char_type(c));
    }
    if (line_number_ == 1 && line->size() >= 3 &&
        line->compare(0, 3, "\xEF\xBB\xBF") == 0) {
      line->erase(0, 3);  // UTF-8 byte-order mark
    }
    if (line->find_first_not_of(" \t\r") == std::string::npos) continue;
    return true;
  }
}

}  // namespace fgs
