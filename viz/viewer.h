// The viewer page: one self-contained HTML file that shows a scene (scene.h) in 3D in any
// browser, offline: the skeletons with an orbit camera (drag to turn, wheel to zoom), a floor
// grid, a timeline scrubber, play/pause (button or space) and speed, and one viewport per
// follower side by side, each with its own copy of the leader.
//
// The page is viz/web/viewer.html with the motion as JSON and viz/web/viewer.js bundled with
// three.js (npm, pinned in viz/web/package.json) by esbuild into one inline script at build
// time; scripts/install-deps.sh installs them. A build without them still builds and says so
// (ViewerAvailable() false, ViewerHtml FailedPrecondition).
//
// The page exposes window.mixmatchViewer {frame, playing, drawn, frames, panels, setFrame(t),
// play(), pause()} for scripts and tests (tests/web/).
//
// Thread safety: free functions without shared state.
#ifndef MIXMATCH_VIZ_VIEWER_H_
#define MIXMATCH_VIZ_VIEWER_H_

#include <string>

#include "absl/status/statusor.h"
#include "viz/scene.h"

namespace mixmatch::viz {

bool ViewerAvailable();

// The page's HTML. InvalidArgument for a bad scene; FailedPrecondition when this build has no
// bundled viewer script.
absl::StatusOr<std::string> ViewerHtml(const Scene& scene);

// The live page of the server (server/live_page.h): viz/web/live.html with viz/web/live.js
// bundled with three.js. FailedPrecondition when this build has no bundled script.
absl::StatusOr<std::string> LivePageHtml();

// The scene as the page's JSON: {"title", "fps", "frames" (T), "joints" [J], "bones"
// [[child, parent]], "leader_color" "#rrggbb", "leader" [T*3J numbers, mm precision],
// "followers" [{"name", "color", "frames" [T*3J], "bvh" (the follower as BVH text,
// model/data/bvh_writer.h, when the scene has bones; the page offers it for download)}]}, with
// "</" written "<\/" so that it can sit inside a <script> element.
std::string SceneJson(const Scene& scene);

}  // namespace mixmatch::viz

#endif  // MIXMATCH_VIZ_VIEWER_H_
