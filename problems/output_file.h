// Output files: written whole to a temporary file beside the target, then
// renamed over it, so that a reader never sees half a file and a run that
// dies leaves any earlier file of that name intact.

#ifndef FGS_PROBLEMS_OUTPUT_FILE_H_
#define FGS_PROBLEMS_OUTPUT_FILE_H_

#include <string>

#include "problems/status.h"

namespace fgs {

Status WriteFileAtomically(const std::string& path,
                           const std::string& contents);

// The shortest decimal form that reads back as the same double.
std::string FormatDouble(double value);

}  // namespace fgs

#endif  // FGS_PROBLEMS_OUTPUT_FILE_H_
