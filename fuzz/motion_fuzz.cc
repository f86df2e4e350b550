// Motion files (model/data/motion_io.h): ParseMotion as SBU text, CSV, JSON or BVH (chosen by
// the last byte), then FormatMotion of what parsed, whose output must parse again.
#include <cstddef>
#include <cstdint>
#include <cstdio>

#include "absl/strings/string_view.h"
#include "fuzz/fuzz_util.h"
#include "model/data/motion_io.h"
#include "model/data/skeleton.h"

namespace {

// Seeds in every writable format, from a small synthetic clip of the SBU skeleton (one and two
// persons), each with the byte that picks its format.
bool WriteMotionSeeds(const std::string& dir) {
  mixmatch::MotionClip clip;
  const mixmatch::Skeleton sk = mixmatch::Skeleton::Sbu15();
  clip.joint_names = sk.joint_names();
  clip.parents = sk.parents();
  clip.fps = 15;
  clip.leader.resize(3, 45);
  for (int i = 0; i < clip.leader.size(); ++i) {
    clip.leader.data()[i] = 0.01f * static_cast<float>(i % 13) + (i % 3 == 2 ? 2.5f : 0.f);
  }
  bool ok = true;
  for (int persons = 1; persons <= 2; ++persons) {
    if (persons == 2) clip.follower = clip.leader.array() + 0.5f;
    const mixmatch::MotionFormat formats[] = {mixmatch::MotionFormat::kSbuText,
                                              mixmatch::MotionFormat::kCsv,
                                              mixmatch::MotionFormat::kJson};
    for (int k = 0; k < 3; ++k) {
      auto text = mixmatch::FormatMotion(clip, formats[k]);
      ok = ok && text.ok() &&
           mixmatch::fuzz::WriteSeed(dir,
                                     std::string("synthetic-") + std::to_string(persons) + "." +
                                         std::string(mixmatch::MotionFormatName(formats[k])),
                                     *text + std::string(1, static_cast<char>(k)));
    }
  }
  return ok;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  mixmatch::fuzz::MaybeWriteSeeds(WriteMotionSeeds);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  using mixmatch::MotionFormat;
  static constexpr MotionFormat kFormats[] = {MotionFormat::kSbuText, MotionFormat::kCsv,
                                              MotionFormat::kJson, MotionFormat::kBvh};
  const MotionFormat format = kFormats[data[size - 1] & 3];
  const absl::string_view text(reinterpret_cast<const char*>(data), size - 1);
  mixmatch::MotionReadOptions options;
  options.sbu_leader = (data[size - 1] >> 2) % 3 - 1;
  auto clip = mixmatch::ParseMotion(text, "fuzz", format, options);
  if (!clip.ok() || format == MotionFormat::kBvh) return 0;
  auto out = mixmatch::FormatMotion(*clip, format);
  if (!out.ok()) return 0;
  // What the writer wrote, the reader reads.
  auto again = mixmatch::ParseMotion(*out, "fuzz-again", format, options);
  if (!again.ok()) {
    std::fprintf(stderr, "written, then refused: %s\n", again.status().ToString().c_str());
    __builtin_trap();
  }
  return 0;
}
