// Status: the result of an operation that input can make fail. It carries a
// one-line message naming the file, the line and the fault.

#ifndef FGS_PROBLEMS_STATUS_H_
#define FGS_PROBLEMS_STATUS_H_

#include <string>
#include <utility>

namespace fgs {

class [[nodiscard]] Status {
 public:
  Status() = default;
  static Status Ok() { return Status(); }
  static Status Error(std::string message) {
    return Status(std::move(message));
  }
  // "file:line: message", or "file: message" when line <= 0.
  static Status AtLine(const std::string& file, int line,
                       const std::string& message) {
    if (line <= 0) return Status(file + ": " + message);
    return Status(file + ":" + std::to_string(line) + ": " + message);
  }

  bool ok() const { return !failed_; }
  const std::string& message() const { return message_; }

 private:
  explicit Status(std::string message)
      : failed_(true), message_(std::move(message)) {}
  bool failed_ = false;
  std::string message_;
};

#define FGS_RETURN_IF_ERROR(expr)              \
  do {                                         \
    ::fgs::Status fgs_status_ = (expr);        \
    if (!fgs_status_.ok()) return fgs_status_; \
  } while (0)

}  // namespace fgs

#endif  // FGS_PROBLEMS_STATUS_H_
