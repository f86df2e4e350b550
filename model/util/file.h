// Small file helpers shared by the readers and writers.
#ifndef MIXMATCH_MODEL_UTIL_FILE_H_
#define MIXMATCH_MODEL_UTIL_FILE_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace mixmatch {

// Whole file as bytes. NotFound when it does not exist, Internal on read errors.
absl::StatusOr<std::string> ReadFileToString(const std::string& path);
// Writes through a temporary file and rename, so readers never see a partial file.
absl::Status WriteFileAtomic(const std::string& path, absl::string_view contents);

// "file:line: message" as every parser reports it.
absl::Status ParseError(absl::string_view file, int line, absl::string_view message);
// Number of the last line of `text` (a final newline does not start a new line); for errors
// found at the end of a file.
int LastLineNumber(absl::string_view text);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_UTIL_FILE_H_
