// BVH text (model/data/bvh_reader.h): ParseBvh with and without End Sites, then what the tools
// do with a parsed rig (its skeleton text, a two-person sequence of it with itself).
#include <cstddef>
#include <cstdint>

#include "absl/strings/string_view.h"
#include "model/data/bvh_reader.h"
#include "model/data/skeleton.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  mixmatch::BvhOptions options;
  // The last byte picks the options, so the rest of the text stays a plausible file.
  const uint8_t flags = size > 0 ? data[size - 1] : 0;
  options.include_end_sites = flags & 1;
  options.strict_frame_count = flags & 2;
  options.scale = flags & 4 ? 0.01 : 1.0;
  auto bvh = mixmatch::ParseBvh(text, "fuzz.bvh", options);
  if (!bvh.ok()) return 0;
  auto sk_text = mixmatch::BvhSkeletonText(*bvh);
  if (sk_text.ok()) {
    // The skeleton text of a parsed rig must read back.
    auto sk = mixmatch::ParseSkeletonText(*sk_text, "bvh-skeleton");
    if (!sk.ok()) __builtin_trap();
  }
  (void)mixmatch::MakeTwoPersonSequence(*bvh, *bvh, "fuzz");
  return 0;
}
