// Writing a scene (scene.h) to a file whose extension says what it becomes:
//   .png   a contact sheet (render.h)       .gif   an animation (render.h)
//   .html  the viewer page (viewer.h)
//
// Thread safety: free functions without shared state.
#ifndef MIXMATCH_VIZ_WRITE_H_
#define MIXMATCH_VIZ_WRITE_H_

#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "viz/render.h"
#include "viz/scene.h"

namespace mixmatch::viz {

// True for a path ending in .png, .gif or .html (case-insensitive).
bool IsPicturePath(absl::string_view path);

// Renders `scene` by the path's extension and writes it atomically. InvalidArgument for
// another extension or a bad scene; the write's error otherwise.
absl::Status WritePicture(const std::string& path, const Scene& scene,
                          const RenderOptions& options = {});

}  // namespace mixmatch::viz

#endif  // MIXMATCH_VIZ_WRITE_H_
