// Skeleton text files (model/data/skeleton.h): ParseSkeletonText, and ToText of what parsed,
// which must parse back.
#include <cstddef>
#include <cstdint>

#include "absl/strings/string_view.h"
#include "model/data/skeleton.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  auto sk = mixmatch::ParseSkeletonText(text, "fuzz.txt");
  if (!sk.ok()) return 0;
  auto again = mixmatch::ParseSkeletonText(sk->ToText(), "fuzz-again.txt");
  if (!again.ok()) __builtin_trap();
  return 0;
}
