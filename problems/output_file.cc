#include "problems/output_file.h"

#include <unistd.h>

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

}  // namespace fgs
