// Pictures of a scene (scene.h): a PNG contact sheet and an animated GIF, drawn and encoded by
// libgd (Debian libgd-dev: lines, discs, its built-in bitmap fonts, and both encoders in one
// small, long-kept C library, so no image format is written by hand here).
//
// Every panel shows the leader (blue) and one follower (its figure's colour) as bones and
// joints over a floor grid, from one fixed camera that frames every frame of every figure:
// a perspective view from 15 degrees above the floor, looking across the line between the two
// people (so neither hides the other), from the side nearer the coordinate origin (for SBU,
// the Kinect camera's side). The panel's caption names the follower, the scene's title (the
// label) and the frame counter are written on it.
//
//   contact sheet: one row per follower, `columns` frames evenly spaced from first to last
//   GIF:           the panels side by side, every frame at the scene's rate (at most
//                  `gif_max_fps`, by taking every n-th frame), looping
//
// Thread safety: free functions without shared state.
#ifndef MIXMATCH_VIZ_RENDER_H_
#define MIXMATCH_VIZ_RENDER_H_

#include <string>

#include "absl/status/statusor.h"
#include "viz/scene.h"

namespace mixmatch::viz {

struct RenderOptions {
  int panel_width = 320;  // pixels of one panel (GIF) or one cell (contact sheet)
  int panel_height = 320;
  int columns = 8;          // contact sheet: frames per row
  double gif_max_fps = 25;  // GIF: frame rate cap (GIF delays are in 1/100 s)
  // InvalidArgument unless panels are 64..2048 pixels, columns 1..64, gif_max_fps in (0, 100].
  absl::Status Validate() const;
};

// PNG bytes. InvalidArgument for a bad scene or options.
absl::StatusOr<std::string> RenderContactSheet(const Scene& scene,
                                               const RenderOptions& options = {});
// Animated GIF bytes. InvalidArgument for a bad scene or options.
absl::StatusOr<std::string> RenderGif(const Scene& scene, const RenderOptions& options = {});

// Where a frame's joints land in a panel: the camera of the panels (for tests and callers that
// draw their own marks). x right, y down, in pixels of a width x height panel.
struct PanelCamera {
  // Fitted to every frame of the leader and the followers.
  static PanelCamera Fit(const Scene& scene, int width, int height);
  // false when the point lies behind the camera.
  bool Project(float x, float y, float z, double* px, double* py) const;
  double eye[3], right[3], up[3], forward[3];
  double scale = 1, offset_x = 0, offset_y = 0;
  double floor_y = 0, centre[3] = {0, 0, 0};
};

}  // namespace mixmatch::viz

#endif  // MIXMATCH_VIZ_RENDER_H_
