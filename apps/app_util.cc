#include "apps/app_util.h"
#ifdef FGS_WITH_MPI
#include "solver/mpi/mpi_exchange.h"
#endif

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <string>
#include <vector>

#include "gflags/gflags.h"
#include "glog/logging.h"

namespace fgs {
namespace {
std::string program_name = "fgs";

// glog output: INFO lines (progress) go to stderr as they come, as glog
// prints them. Warnings and errors (fgs' own, and Ceres' when an evaluation
// fails) are held back until the program ends: after a success they are
// printed; after a failure Fail() drops them, so that a bad input gets
// exactly one line on stderr. With --v=1 or more, glog prints everything to
// stderr as it comes instead.
class DeferredLog : public google::LogSink {
 public:
  void send(google::LogSeverity severity, const char* /*full_filename*/,
            const char* base_filename, int line,
            const google::LogMessageTime& time, const char* message,
            size_t length) override {
    const std::string text =
        ToString(severity, base_filename, line, time, message, length);
    std::lock_guard<std::mutex> lock(mutex_);
    if (severity < google::GLOG_WARNING) {
      std::cerr << text << std::endl;
      return;
    }
    if (dropped_) return;
    if (lines_.size() >= kMaxLines) {
      ++skipped_;
      return;
    }
    lines_.push_back(text);
  }
  void Drop() {
    std::lock_guard<std::mutex> lock(mutex_);
    dropped_ = true;
    lines_.clear();
  }
  void Flush() {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const std::string& line : lines_) std::cerr << line << "\n";
    if (skipped_ > 0) {
      std::cerr << program_name << ": " << skipped_
                << " more warnings not shown\n";
    }
    lines_.clear();
    std::cerr.flush();
  }

 private:
  static constexpr size_t kMaxLines = 1000;
  std::mutex mutex_;
  std::vector<std::string> lines_;
  size_t skipped_ = 0;
  bool dropped_ = false;
};

DeferredLog& Log() {
  static DeferredLog* log = new DeferredLog;  // never destroyed: glog holds it
  return *log;
}

}  // namespace

void InitProgram(const char* usage, int* argc, char*** argv) {
  const std::string path = (*argv)[0];
  program_name = path.substr(path.find_last_of('/') + 1);
  gflags::SetUsageMessage(usage);
  // --help lists this program's own flags, not those of glog and gflags
  // (--helpfull still lists everything), and exits 0.
  for (int i = 1; i < *argc; ++i) {
    const std::string arg = (*argv)[i];
    if (arg == "--help" || arg == "-help" || arg == "-h") {
      std::cout << program_name << ": " << usage << "\n\nflags:\n";
      std::vector<gflags::CommandLineFlagInfo> flags;
      gflags::GetAllFlags(&flags);
      const std::string own = "/" + program_name + ".cc";
      for (const auto& flag : flags) {
        const std::string& file = flag.filename;
        if (file.size() >= own.size() &&
            file.compare(file.size() - own.size(), own.size(), own) == 0) {
          std::cout << gflags::DescribeOneFlag(flag);
        }
      }
      std::exit(0);
    }
  }
  gflags::SetVersionString("0.1.0");
  gflags::ParseCommandLineFlags(argc, argv, /*remove_flags=*/true);
  google::InitGoogleLogging((*argv)[0]);
  if (FLAGS_v > 0) {
    FLAGS_logtostderr = true;
    return;
  }
  FLAGS_logtostderr = false;
  FLAGS_alsologtostderr = false;
  FLAGS_stderrthreshold = google::GLOG_FATAL;  // a crash still says why
  for (int severity = 0; severity < google::NUM_SEVERITIES; ++severity) {
    google::SetLogDestination(severity, "");  // no log files
  }
  google::AddLogSink(&Log());
  std::atexit([] { Log().Flush(); });
}

namespace {
bool silent = false;  // an MPI rank other than 0
}  // namespace

#ifdef FGS_WITH_MPI
struct ProgramRanks::Session {
  Session(int* argc, char*** argv) : mpi(argc, argv) {}
  MpiSession mpi;
};
#else
struct ProgramRanks::Session {
  Session(int*, char***) {}
};
#endif

ProgramRanks::ProgramRanks(int* argc, char*** argv)
    : session_(std::make_unique<Session>(argc, argv)) {
#ifdef FGS_WITH_MPI
  exchange_ = session_->mpi.exchange();
#endif
  if (rank() != 0) {
    silent = true;
    FLAGS_minloglevel = google::GLOG_ERROR;
  }
}

ProgramRanks::~ProgramRanks() = default;

int Fail(const Status& status) {
  Log().Drop();
  if (silent) return 1;
  // One line of printable text: control characters (from a binary file's
  // bytes quoted in the message) become '?', and a very long message (a
  // long field quoted) keeps its start, with the file and line, and its end,
  // with the fault.
  std::string message = status.message();
  for (char& c : message) {
    if (c == '\n' || c == '\r' || c == '\t') {
      c = ' ';
    } else if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      c = '?';
    }
  }
  if (message.size() > 1000) {
    message =
        message.substr(0, 600) + " ... " + message.substr(message.size() - 300);
  }
  std::cerr << program_name << ": error: " << message << std::endl;
  return 1;
}

void Warn(const std::string& message) {
  if (silent) return;
  std::cerr << program_name << ": warning: " << message << std::endl;
}

Progress* ProgramProgress(bool quiet, double period_seconds) {
  static Progress* progress = nullptr;
  if (progress == nullptr) {
    progress = quiet ? new Progress()
                     : new Progress(
                           [](const std::string& line) {
                             std::cerr << program_name << ": " << line
                                       << std::endl;
                           },
                           period_seconds);
  }
  return progress;
}

void PrintFit(const FitReport& fit) {
  std::cout << "fit (chi2/dof about 1 when the model and its noise are "
               "right):\n";
  for (const std::string& line : fit.Lines()) {
    std::cout << "  " << line << "\n";
  }
  for (const std::string& w : fit.Warnings()) Warn(w);
}

Status RequireFlags(
    const std::vector<std::pair<std::string, std::string>>& flags) {
  for (const auto& [name, value] : flags) {
    if (value.empty())
      return Status::Error("--" + name + " is required (see --help)");
  }
  return Status::Ok();
}

Status CheckOutputs(
    const std::vector<std::pair<std::string, std::string>>& inputs,
    const std::vector<std::pair<std::string, std::string>>& outputs) {
  for (const auto& [name, path] : outputs) {
    if (path.empty()) continue;
    std::error_code error;
    if (std::filesystem::is_directory(path, error)) {
      return Status::AtLine(path, 0, "--" + name + " is a directory");
    }
    std::string folder = std::filesystem::path(path).parent_path().string();
    if (folder.empty()) folder = ".";
    if (!std::filesystem::is_directory(folder, error)) {
      return Status::AtLine(
          path, 0, "--" + name + ": the folder " + folder + " does not exist");
    }
    if (access(folder.c_str(), W_OK) != 0) {
      return Status::AtLine(
          path, 0, "--" + name + ": the folder " + folder + " is not writable");
    }
  }
  // The same file: the same path once resolved, or (hard links) the same
  // inode of an existing file.
  auto same = [](const std::string& a, const std::string& b) {
    std::error_code error;
    const auto ca = std::filesystem::weakly_canonical(a, error);
    const auto cb = std::filesystem::weakly_canonical(b, error);
    if (!error && ca == cb) return true;
    return std::filesystem::equivalent(a, b, error) && !error;
  };
  for (size_t i = 0; i < outputs.size(); ++i) {
    const auto& [name, path] = outputs[i];
    if (path.empty()) continue;
    for (const auto& [in_name, in_path] : inputs) {
      if (in_path.empty()) continue;
      // A list flag (--logs=a.csv,b.csv): each of its files.
      size_t start = 0;
      while (start <= in_path.size()) {
        size_t end = in_path.find(',', start);
        if (end == std::string::npos) end = in_path.size();
        const std::string file = in_path.substr(start, end - start);
        if (!file.empty() && same(path, file)) {
          return Status::Error("--" + name + " is the same file as --" +
                               in_name + " (" + file +
                               "): it would be overwritten");
        }
        start = end + 1;
      }
    }
    for (size_t j = 0; j < i; ++j) {
      if (!outputs[j].second.empty() && same(path, outputs[j].second)) {
        return Status::Error("--" + name + " and --" + outputs[j].first +
                             " are the same file (" + path + ")");
      }
    }
  }
  return Status::Ok();
}

Status NoPositionalArguments(int argc, char** argv) {
  if (argc > 1) {
    return Status::Error(std::string("unexpected argument '") + argv[1] +
                         "' (flags are --name=value; see --help)");
  }
  return Status::Ok();
}

}  // namespace fgs
