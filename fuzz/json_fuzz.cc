// The JSON parser (model/util/json.h), meant for untrusted input: Parse, then Dump of what
// parsed, which must parse back to the same text (compact and pretty).
#include <cstddef>
#include <cstdint>
#include <string>

#include "absl/strings/string_view.h"
#include "model/util/json.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  auto j = mixmatch::Json::Parse(text);
  if (!j.ok()) return 0;
  const std::string compact = j->Dump();
  auto again = mixmatch::Json::Parse(compact);
  if (!again.ok() || again->Dump() != compact) __builtin_trap();
  auto pretty = mixmatch::Json::Parse(j->Dump(2));
  if (!pretty.ok() || pretty->Dump() != compact) __builtin_trap();
  return 0;
}
