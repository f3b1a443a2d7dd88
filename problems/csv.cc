#include "problems/csv.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>

namespace fgs {
namespace {

std::string_view Trim(std::string_view s) {
  size_t b = 0;
  size_t e = s.size();
  while (b < e && (s[b] == ' ' || s[b] == '\t' || s[b] == '\r')) ++b;
  while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r')) {
    --e;
  }
  return s.substr(b, e - b);
}

// Longest line accepted (a file without newlines, or /dev/zero, must not make
// the reader grow without bound).
constexpr size_t kMaxLine = 1 << 16;
constexpr size_t kBufferSize = 1 << 20;

}  // namespace

void SplitCsvFields(std::string_view line,
                    std::vector<std::string_view>* fields) {
  fields->clear();
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    if (comma == std::string_view::npos) {
      fields->push_back(Trim(line.substr(start)));
      return;
    }
    fields->push_back(Trim(line.substr(start, comma - start)));
    start = comma + 1;
  }
}

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string_view> views;
  SplitCsvFields(line, &views);
  return std::vector<std::string>(views.begin(), views.end());
}

bool ParseFiniteDouble(std::string_view field, double* value) {
  if (field.empty()) return false;
  // Decimal numbers only: hexadecimal ("0x1p3"), "inf", "nan" and blanks
  // never reach the parser.
  for (const char c : field) {
    if (!((c >= '0' && c <= '9') || c == '.' || c == '-' || c == '+' ||
          c == 'e' || c == 'E')) {
      return false;
    }
  }
  // from_chars takes no leading '+'.
  std::string_view digits = field;
  if (digits[0] == '+') {
    digits.remove_prefix(1);
    if (digits.empty() || digits[0] == '-' || digits[0] == '+') return false;
  }
  double v = 0.0;
  const auto [end, error] =
      std::from_chars(digits.data(), digits.data() + digits.size(), v);
  if (end != digits.data() + digits.size()) return false;
  if (error == std::errc::result_out_of_range) {
    // Overflow is not finite; underflow (a tiny or zero result) is a
    // valid, if small, number: strtod tells them apart.
    const std::string copy(digits);
    errno = 0;
    v = std::strtod(copy.c_str(), nullptr);
  } else if (error != std::errc()) {
    return false;
  }
  if (!std::isfinite(v)) return false;
  *value = v;
  return true;
}

LineReader::LineReader(const std::string& path) : path_(path) {
  struct stat st;
  if (stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) {
    status_ = Status::AtLine(path, 0, "cannot read: it is a directory");
    return;
  }
  fd_ = ::open(path.c_str(), O_RDONLY);
  if (fd_ < 0) {
    status_ = Status::AtLine(
        path, 0, std::string("cannot open the file: ") + std::strerror(errno));
    return;
  }
  buffer_.resize(kBufferSize);
}

LineReader::~LineReader() {
  if (fd_ >= 0) ::close(fd_);
}

bool LineReader::Fill() {
  if (eof_) return false;
  if (begin_ > 0) {
    std::memmove(buffer_.data(), buffer_.data() + begin_, end_ - begin_);
    end_ -= begin_;
    begin_ = 0;
  }
  // read(2), not fread: from a pipe it returns what has arrived, so a
  // reader fed as data arrive (the sliding window) sees each row at once.
  ssize_t got;
  do {
    got = ::read(fd_, buffer_.data() + end_, buffer_.size() - end_);
  } while (got < 0 && errno == EINTR);
  if (got <= 0) {
    if (got < 0) {
      status_ =
          Error(std::string("cannot read the file: ") + std::strerror(errno));
    }
    eof_ = true;
    return false;
  }
  end_ += static_cast<size_t>(got);
  return true;
}

bool LineReader::Next(std::string_view* line) {
  if (!status_.ok() || fd_ < 0) return false;
  while (true) {
    // One line: up to the next '\n' (or the end of the file).
    const char* newline = nullptr;
    size_t searched = 0;
    while (true) {
      const size_t available = end_ - begin_;
      newline = static_cast<const char*>(std::memchr(
          buffer_.data() + begin_ + searched, '\n', available - searched));
      if (newline != nullptr) break;
      searched = available;
      if (available > kMaxLine) {
        ++line_number_;
        status_ = std::memchr(buffer_.data() + begin_, '\0', available)
                      ? Error("not a text file (it contains NUL bytes)")
                      : Error("line is longer than 65536 characters");
        return false;
      }
      if (!Fill()) break;
    }
    if (!status_.ok()) return false;
    const char* start = buffer_.data() + begin_;
    size_t length;
    if (newline != nullptr) {
      length = static_cast<size_t>(newline - start);
      begin_ += length + 1;
    } else {
      if (begin_ == end_) return false;  // the end of the file
      length = end_ - begin_;
      begin_ = end_;
    }
    ++line_number_;
    if (length > kMaxLine) {
      status_ = Error("line is longer than 65536 characters");
      return false;
    }
    std::string_view text(start, length);
    if (std::memchr(text.data(), '\0', text.size()) != nullptr) {
      status_ = Error("not a text file (it contains NUL bytes)");
      return false;
    }
    if (line_number_ == 1 && text.size() >= 3 &&
        text.compare(0, 3, "\xEF\xBB\xBF") == 0) {
      text.remove_prefix(3);  // UTF-8 byte-order mark
    }
    if (text.find_first_not_of(" \t\r") == std::string_view::npos) continue;
    *line = text;
    return true;
  }
}

bool LineReader::Next(std::string* line) {
  std::string_view view;
  if (!Next(&view)) return false;
  line->assign(view.data(), view.size());
  return true;
}

}  // namespace fgs
