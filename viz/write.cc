#include "viz/write.h"

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "model/util/file.h"
#include "viz/viewer.h"

namespace mixmatch::viz {

bool IsPicturePath(absl::string_view path) {
  const std::string p = absl::AsciiStrToLower(path);
  return absl::EndsWith(p, ".png") || absl::EndsWith(p, ".gif") || absl::EndsWith(p, ".html");
}

absl::Status WritePicture(const std::string& path, const Scene& scene,
                          const RenderOptions& options) {
  const std::string p = absl::AsciiStrToLower(path);
  absl::StatusOr<std::string> bytes;
  if (absl::EndsWith(p, ".png")) {
    bytes = RenderContactSheet(scene, options);
  } else if (absl::EndsWith(p, ".gif")) {
    bytes = RenderGif(scene, options);
  } else if (absl::EndsWith(p, ".html")) {
    bytes = ViewerHtml(scene);
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": a picture must end in .png, .gif or .html"));
  }
  if (!bytes.ok()) return bytes.status();
  return WriteFileAtomic(path, *bytes);
}

}  // namespace mixmatch::viz
