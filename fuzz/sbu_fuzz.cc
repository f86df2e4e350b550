// SBU skeleton_pos.txt text (model/data/sbu_reader.h): ParseSbuSequence in both unit systems,
// which also runs the leader rule (leader.h) on whatever parses.
#include <cstddef>
#include <cstdint>

#include "absl/strings/string_view.h"
#include "model/data/sbu_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  const mixmatch::Units units =
      size > 0 && (data[size - 1] & 1) ? mixmatch::Units::kSbuRaw : mixmatch::Units::kMetres;
  auto seq = mixmatch::ParseSbuSequence(text, "fuzz.txt", "s01s02/03/001", units);
  if (seq.ok()) mixmatch::ConvertSbuUnits(&*seq, mixmatch::Units::kSbuRaw);
  return 0;
}
