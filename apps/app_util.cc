#include "apps/app_util.h"

#include <cstdlib>
#include <iostream>
#include <vector>

#include "gflags/gflags.h"
#include "glog/logging.h"

namespace fgs {
namespace {
std::string program_name = "fgs";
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
  FLAGS_logtostderr = true;
  google::InitGoogleLogging((*argv)[0]);
}

int Fail(const Status& status) {
  std::string message = status.message();
  for (char& c : message) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  std::cerr << program_name << ": error: " << message << std::endl;
  return 1;
}

Status RequireFlags(
    const std::vector<std::pair<std::string, std::string>>& flags) {
  for (const auto& [name, value] : flags) {
    if (value.empty())
      return Status::Error("--" + name + " is required (see --help)");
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
