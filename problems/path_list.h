// Lists of files given to one flag (fgs_calibrate --logs/--truths,
// fgs_smooth --logs): a comma list, `a.csv,b.csv`, or a list file,
// `@logs.txt`, with one path per line (docs/fleet.md).
//
// A list file: blank lines and lines whose first non-blank character is '#'
// are skipped; each path is trimmed of surrounding whitespace; a relative
// path is relative to the list file's folder (so that a list kept next to
// its logs works from anywhere), an absolute one is taken as it is. Comma
// items and list files may be mixed (`--logs=@day1.txt,@day2.txt,extra.csv`);
// a relative comma item, and the list file's own path, are relative to the
// working directory. A list file does not name other list files.
//
// Every path must name an existing file, and no file may be named twice
// (the same log counted twice would count its information twice); each
// error is one line that names the list file and the line (both lines for a
// duplicate).

#ifndef FGS_PROBLEMS_PATH_LIST_H_
#define FGS_PROBLEMS_PATH_LIST_H_

#include <string>
#include <vector>

#include "problems/status.h"

namespace fgs {

struct PathList {
  std::string flag;                // the flag's name, "logs"
  std::vector<std::string> paths;  // as the programs open them
  // Where each path was given: its list file ("" for a comma item) and the
  // line in it (the 1-based item number for a comma item).
  std::vector<std::string> list_files;
  std::vector<int> lines;

  size_t size() const { return paths.size(); }
  // "logs.txt:3" for a list file's line, "--logs item 2" for a comma item.
  std::string Where(size_t i) const;
  // The list files named, each once, "@a.txt, @b.txt" ("" if none).
  std::string ListFiles() const;
};

// Expands a flag's value. flag names it in messages ("logs" for --logs).
// An empty value gives an empty list (the caller decides whether the flag
// is required); a list file that names no path is an error.
Status ExpandPathList(const std::string& flag, const std::string& value,
                      PathList* list);

// The same, for callers that need only the paths.
Status ExpandPathList(const std::string& flag_value,
                      std::vector<std::string>* paths);

// An error unless the lists have the same length (one truth per log): it
// names both flags and their counts, and, for a list file, the line of the
// first path that has no partner.
Status CheckSameLength(const PathList& a, const PathList& b);

// An error if a file is named twice (compared once resolved, so that
// `./a.csv` and `a.csv` are the same), naming both places.
Status CheckNoDuplicates(const PathList& list);

// Two lists that pair up (fgs_calibrate --logs and --truths): each expanded,
// then, if b is given, their lengths compared (a count mismatch is the
// likelier fault, so it is reported first), then each checked for
// duplicates.
Status ExpandPairedPathLists(const std::string& flag_a,
                             const std::string& value_a,
                             const std::string& flag_b,
                             const std::string& value_b, PathList* a,
                             PathList* b);

}  // namespace fgs

#endif  // FGS_PROBLEMS_PATH_LIST_H_
