#include "solver/window_output.h"

#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "problems/output_file.h"
#include "problems/trajectory.h"

namespace fgs {

EstimateStream::~EstimateStream() {
  if (file_ != nullptr) std::fclose(file_);
  if (!tmp_.empty()) std::remove(tmp_.c_str());
}

Status EstimateStream::Fault() {
  const std::string why = std::strerror(errno);
  if (file_ != nullptr) std::fclose(file_);
  file_ = nullptr;
  if (!tmp_.empty()) std::remove(tmp_.c_str());
  tmp_.clear();
  return Status::AtLine(path_, 0, "cannot write: " + why);
}

Status EstimateStream::Open(const std::string& path, int n) {
  if (path.empty()) return Status::Error("output path is empty");
  path_ = path;
  n_ = n;
  tmp_ = path + ".tmp." + std::to_string(getpid());
  file_ = std::fopen(tmp_.c_str(), "wb");
  if (file_ == nullptr) {
    tmp_.clear();
    return Status::AtLine(path_, 0,
                          std::string("cannot write: ") + std::strerror(errno));
  }
  line_ = "t";
  for (int i = 1; i <= n; ++i) line_ += ",x" + std::to_string(i);
  for (const std::string& name : CovarianceColumnNames(n)) line_ += "," + name;
  line_ += "\n";
  if (std::fwrite(line_.data(), 1, line_.size(), file_) != line_.size()) {
    return Fault();
  }
  return Status::Ok();
}

Status EstimateStream::Write(const WindowEstimate& e) {
  if (file_ == nullptr) return Status::AtLine(path_, 0, "not open");
  line_ = FormatDouble(e.t);
  for (int i = 0; i < n_; ++i) line_ += "," + FormatDouble(e.x[i]);
  for (int i = 0; i < n_; ++i) {
    for (int j = i; j < n_; ++j) line_ += "," + FormatDouble(e.P(i, j));
  }
  line_ += "\n";
  if (std::fwrite(line_.data(), 1, line_.size(), file_) != line_.size()) {
    return Fault();
  }
  ++rows_;
  return Status::Ok();
}

Status EstimateStream::Commit() {
  if (file_ == nullptr) return Status::AtLine(path_, 0, "not open");
  bool ok = std::fflush(file_) == 0;
  ok = (fsync(fileno(file_)) == 0) && ok;
  ok = (std::fclose(file_) == 0) && ok;
  file_ = nullptr;
  if (!ok || std::rename(tmp_.c_str(), path_.c_str()) != 0) return Fault();
  tmp_.clear();
  return Status::Ok();
}

}  // namespace fgs
