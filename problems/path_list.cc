#include "problems/path_list.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

namespace fgs {
namespace {

namespace fs = std::filesystem;

std::string Trim(const std::string& s) {
  const char* kSpace = " \t\r\n\f\v";
  const size_t begin = s.find_first_not_of(kSpace);
  if (begin == std::string::npos) return "";
  const size_t end = s.find_last_not_of(kSpace);
  return s.substr(begin, end - begin + 1);
}

// An error unless path (the given path, resolved) is an existing file that
// is not a directory, naming the list file and line, or the comma item.
Status CheckExists(const std::string& path, const std::string& given,
                   const std::string& list_file, int line,
                   const std::string& flag) {
  std::error_code error;
  const fs::file_status st = fs::status(path, error);
  std::string fault;
  if (!fs::exists(st)) {
    fault = "does not exist";
  } else if (fs::is_directory(st)) {
    fault = "is a directory, not a file";
  } else {
    return Status::Ok();
  }
  if (list_file.empty()) {
    // A comma item: the file itself is the place, as the readers say it.
    return Status::AtLine(path, 0,
                          "cannot open the file: it " + fault + " (--" + flag +
                              " item " + std::to_string(line) + ")");
  }
  std::string message = "the listed file '" + given + "' " + fault;
  if (path != given) message += " (looked for " + path + ")";
  if (!given.empty() && given[0] == '@' && fault == "does not exist") {
    message += "; a list file cannot name another list file";
  }
  return Status::AtLine(list_file, line, message);
}

Status ReadListFile(const std::string& flag, const std::string& list_file,
                    PathList* list) {
  std::error_code error;
  if (fs::is_directory(list_file, error)) {
    return Status::AtLine(list_file, 0,
                          "the list file of --" + flag + " is a directory");
  }
  std::ifstream in(list_file);
  if (!in) {
    return Status::AtLine(
        list_file, 0,
        "cannot open the list file of --" + flag + ": " + std::strerror(errno));
  }
  const fs::path folder = fs::path(list_file).parent_path();
  const size_t before = list->size();
  std::string raw;
  for (int line = 1; std::getline(in, raw); ++line) {
    if (line == 1 && raw.rfind("\xEF\xBB\xBF", 0) == 0) raw = raw.substr(3);
    const std::string given = Trim(raw);
    if (given.empty() || given[0] == '#') continue;
    if (given.find('\0') != std::string::npos) {
      return Status::AtLine(list_file, line,
                            "a NUL byte in the path: is this a list file?");
    }
    const fs::path p(given);
    const std::string path =
        p.is_absolute() || folder.empty() ? given : (folder / p).string();
    FGS_RETURN_IF_ERROR(CheckExists(path, given, list_file, line, flag));
    list->paths.push_back(path);
    list->list_files.push_back(list_file);
    list->lines.push_back(line);
  }
  if (in.bad()) {
    return Status::AtLine(
        list_file, 0,
        std::string("cannot read the list file: ") + std::strerror(errno));
  }
  if (list->size() == before) {
    return Status::AtLine(list_file, 0,
                          "the list file of --" + flag +
                              " names no files (only blank lines and "
                              "comments)");
  }
  return Status::Ok();
}

Status ExpandWithoutDuplicateCheck(const std::string& flag,
                                   const std::string& value, PathList* list) {
  *list = PathList();
  list->flag = flag;
  if (value.empty()) return Status::Ok();
  size_t start = 0;
  for (int item = 1;; ++item) {
    const size_t comma = value.find(',', start);
    const std::string given = value.substr(
        start, comma == std::string::npos ? std::string::npos : comma - start);
    if (given.empty()) {
      return Status::Error("--" + flag + " has an empty file name in '" +
                           value + "'");
    }
    if (given[0] == '@') {
      const std::string list_file = given.substr(1);
      if (list_file.empty()) {
        return Status::Error("--" + flag +
                             ": '@' must be followed by a list file's name "
                             "(--" +
                             flag + "=@logs.txt)");
      }
      FGS_RETURN_IF_ERROR(ReadListFile(flag, list_file, list));
    } else {
      FGS_RETURN_IF_ERROR(CheckExists(given, given, "", item, flag));
      list->paths.push_back(given);
      list->list_files.push_back("");
      list->lines.push_back(item);
    }
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return Status::Ok();
}

}  // namespace

// The same file named twice: the second place names the first.
Status CheckNoDuplicates(const PathList& list) {
  std::map<std::string, size_t> seen;
  for (size_t i = 0; i < list.size(); ++i) {
    std::error_code error;
    fs::path key = fs::weakly_canonical(list.paths[i], error);
    if (error) key = fs::absolute(list.paths[i], error).lexically_normal();
    const auto [it, inserted] = seen.emplace(key.string(), i);
    if (inserted) continue;
    const size_t first = it->second;
    std::string also;
    if (list.list_files[first] == list.list_files[i] &&
        !list.list_files[i].empty()) {
      also = "line " + std::to_string(list.lines[first]);
    } else {
      also = list.Where(first);
    }
    const std::string message = "'" + list.paths[i] + "' is named twice in --" +
                                list.flag + " (also at " + also + ")";
    if (list.list_files[i].empty()) {
      return Status::Error(list.Where(i) + ": " + message);
    }
    return Status::AtLine(list.list_files[i], list.lines[i], message);
  }
  return Status::Ok();
}

std::string PathList::Where(size_t i) const {
  if (list_files[i].empty()) {
    return "--" + flag + " item " + std::to_string(lines[i]);
  }
  return list_files[i] + ":" + std::to_string(lines[i]);
}

std::string PathList::ListFiles() const {
  std::string out;
  for (size_t i = 0; i < list_files.size(); ++i) {
    if (list_files[i].empty()) continue;
    if (i > 0 && list_files[i] == list_files[i - 1]) continue;
    out += (out.empty() ? "@" : ", @") + list_files[i];
  }
  return out;
}

Status ExpandPathList(const std::string& flag, const std::string& value,
                      PathList* list) {
  FGS_RETURN_IF_ERROR(ExpandWithoutDuplicateCheck(flag, value, list));
  return CheckNoDuplicates(*list);
}

Status ExpandPairedPathLists(const std::string& flag_a,
                             const std::string& value_a,
                             const std::string& flag_b,
                             const std::string& value_b, PathList* a,
                             PathList* b) {
  FGS_RETURN_IF_ERROR(ExpandWithoutDuplicateCheck(flag_a, value_a, a));
  FGS_RETURN_IF_ERROR(ExpandWithoutDuplicateCheck(flag_b, value_b, b));
  if (b->size() > 0) FGS_RETURN_IF_ERROR(CheckSameLength(*a, *b));
  FGS_RETURN_IF_ERROR(CheckNoDuplicates(*a));
  return CheckNoDuplicates(*b);
}

Status ExpandPathList(const std::string& flag_value,
                      std::vector<std::string>* paths) {
  PathList list;
  FGS_RETURN_IF_ERROR(ExpandPathList("logs", flag_value, &list));
  *paths = list.paths;
  return Status::Ok();
}

Status CheckSameLength(const PathList& a, const PathList& b) {
  if (a.size() == b.size()) return Status::Ok();
  auto named = [](const PathList& l) {
    const std::string files = l.ListFiles();
    return files.empty() ? "" : " (" + files + ")";
  };
  // The message the comma lists always gave, with the list files named.
  std::string message = "--" + b.flag + " names " + std::to_string(b.size()) +
                        " file(s)" + named(b) + " but --" + a.flag + " names " +
                        std::to_string(a.size()) + named(a) + ": give one --" +
                        b.flag + " file per --" + a.flag +
                        " file, in the same order";
  // The first path without a partner, where it was given.
  const PathList& longer = a.size() > b.size() ? a : b;
  const size_t i = std::min(a.size(), b.size());
  if (longer.list_files[i].empty()) return Status::Error(message);
  return Status::AtLine(longer.list_files[i], longer.lines[i],
                        message + " ('" + longer.paths[i] + "' has none)");
}

}  // namespace fgs
