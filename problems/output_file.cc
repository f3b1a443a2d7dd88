#include "problems/output_file.h"

#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstring>

namespace fgs {

Status WriteFileAtomically(const std::string& path,
                           const std::string& contents) {
  if (path.empty()) return Status::Error("output path is empty");
  const std::string tmp = path + ".tmp." + std::to_string(getpid());
  FILE* f = std::fopen(tmp.c_str(), "wb");
  if (f == nullptr) {
    return Status::AtLine(path, 0,
                          std::string("cannot write: ") + std::strerror(errno));
  }
  const size_t written = std::fwrite(contents.data(), 1, contents.size(), f);
  bool ok = written == contents.size();
  ok = (std::fflush(f) == 0) && ok;
  ok = (fsync(fileno(f)) == 0) && ok;
  ok = (std::fclose(f) == 0) && ok;
  if (!ok || std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    return Status::AtLine(path, 0, "cannot write: " + why);
  }
  return Status::Ok();
}

std::string FormatDouble(double value) {
  char buffer[32];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, result.ptr);
}

void AppendDouble(std::string* out, double value) {
  char buffer[32];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  out->append(buffer, result.ptr);
}

AtomicFileWriter::AtomicFileWriter(const std::string& path)
    : path_(path), tmp_(path + ".tmp." + std::to_string(getpid())) {
  if (path.empty()) {
    error_ = EINVAL;
    return;
  }
  file_ = std::fopen(tmp_.c_str(), "wb");
  if (file_ == nullptr) error_ = errno;
  buffer_.reserve(kFlushSize + (kFlushSize >> 4));
}

AtomicFileWriter::~AtomicFileWriter() {
  if (file_ != nullptr) std::fclose(file_);
  if (!committed_ && !path_.empty()) std::remove(tmp_.c_str());
}

void AtomicFileWriter::Flush() {
  if (file_ != nullptr && error_ == 0 && !buffer_.empty() &&
      std::fwrite(buffer_.data(), 1, buffer_.size(), file_) != buffer_.size()) {
    error_ = errno != 0 ? errno : EIO;
  }
  buffer_.clear();
}

Status AtomicFileWriter::Commit() {
  if (path_.empty()) return Status::Error("output path is empty");
  Flush();
  if (file_ != nullptr && error_ == 0) {
    if (std::fflush(file_) != 0 || fsync(fileno(file_)) != 0) error_ = errno;
  }
  if (file_ != nullptr) {
    if (std::fclose(file_) != 0 && error_ == 0) error_ = errno;
    file_ = nullptr;
  }
  if (error_ == 0 && std::rename(tmp_.c_str(), path_.c_str()) != 0) {
    error_ = errno;
  }
  if (error_ != 0) {
    std::remove(tmp_.c_str());
    return Status::AtLine(
        path_, 0, std::string("cannot write: ") + std::strerror(error_));
  }
  committed_ = true;
  return Status::Ok();
}

}  // namespace fgs
