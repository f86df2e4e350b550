#include "viz/render.h"

#include <gd.h>
#include <gdfontmb.h>
#include <gdfonts.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mixmatch::viz {
namespace {

constexpr double kElevation = 15 * M_PI / 180;  // camera above the floor
constexpr int kMargin = 12;                     // pixels around the figures
constexpr int kTextBand = 16;                   // pixels of caption above and below

struct GdImageDeleter {
  void operator()(gdImage* im) const { gdImageDestroy(im); }
};
using ImagePtr = std::unique_ptr<gdImage, GdImageDeleter>;

double Dot(const double* a, const double* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
void Normalize(double* v) {
  const double n = std::sqrt(Dot(v, v));
  if (n > 0) {
    for (int i = 0; i < 3; ++i) v[i] /= n;
  }
}

// Mean position of every joint of every frame of `f`.
void Mean(const Frames& f, double* out) {
  out[0] = out[1] = out[2] = 0;
  const int64_t n = f.rows() * (f.cols() / 3);
  for (int64_t t = 0; t < f.rows(); ++t) {
    for (int64_t j = 0; j < f.cols() / 3; ++j) {
      for (int i = 0; i < 3; ++i) out[i] += f(t, 3 * j + i);
    }
  }
  for (int i = 0; i < 3; ++i) out[i] /= std::max<int64_t>(1, n);
}

// The palette, allocated in the same order on every image so that one GIF colour map serves
// every frame.
struct Palette {
  int background, grid, text, leader;
  std::vector<int> followers;
};
Palette Allocate(gdImage* im, const Scene& scene) {
  Palette p;
  p.background = gdImageColorAllocate(im, 250, 250, 248);
  p.grid = gdImageColorAllocate(im, 205, 205, 200);
  p.text = gdImageColorAllocate(im, 40, 40, 40);
  p.leader = gdImageColorAllocate(im, kLeaderColor[0], kLeaderColor[1], kLeaderColor[2]);
  for (const Figure& f : scene.followers) {
    p.followers.push_back(gdImageColorAllocate(im, f.color[0], f.color[1], f.color[2]));
  }
  return p;
}

void Text(gdImage* im, gdFontPtr font, int x, int y, const std::string& s, int color) {
  std::string copy = s;
  gdImageString(im, font, x, y, reinterpret_cast<unsigned char*>(copy.data()), color);
}

// The floor grid: lines every 0.5 m over 5 x 5 m around the scene's centre.
void DrawFloor(gdImage* im, const PanelCamera& cam, int ox, int oy, int color) {
  gdImageSetThickness(im, 1);
  const double step = 0.5, half = 2.5;
  for (int axis = 0; axis < 2; ++axis) {
    for (double a = -half; a <= half + 1e-9; a += step) {
      double p0[3], p1[3];
      p0[1] = p1[1] = cam.floor_y;
      p0[axis == 0 ? 0 : 2] = p1[axis == 0 ? 0 : 2] = cam.centre[axis == 0 ? 0 : 2] + a;
      p0[axis == 0 ? 2 : 0] = cam.centre[axis == 0 ? 2 : 0] - half;
      p1[axis == 0 ? 2 : 0] = cam.centre[axis == 0 ? 2 : 0] + half;
      double x0, y0, x1, y1;
      if (cam.Project(p0[0], p0[1], p0[2], &x0, &y0) &&
          cam.Project(p1[0], p1[1], p1[2], &x1, &y1)) {
        gdImageLine(im, ox + static_cast<int>(x0), oy + static_cast<int>(y0),
                    ox + static_cast<int>(x1), oy + static_cast<int>(y1), color);
      }
    }
  }
}

void DrawFigure(gdImage* im, const PanelCamera& cam, const Frames& f, int t,
                const std::vector<std::pair<int, int>>& bones, int head, int ox, int oy, int color,
                int thickness) {
  const int J = static_cast<int>(f.cols() / 3);
  std::vector<double> px(J), py(J);
  std::vector<bool> seen(J);
  for (int j = 0; j < J; ++j) {
    seen[j] = cam.Project(f(t, 3 * j), f(t, 3 * j + 1), f(t, 3 * j + 2), &px[j], &py[j]);
  }
  gdImageSetThickness(im, thickness);
  for (auto [c, p] : bones) {
    if (seen[c] && seen[p]) {
      gdImageLine(im, ox + static_cast<int>(px[c]), oy + static_cast<int>(py[c]),
                  ox + static_cast<int>(px[p]), oy + static_cast<int>(py[p]), color);
    }
  }
  gdImageSetThickness(im, 1);
  for (int j = 0; j < J; ++j) {
    if (!seen[j]) continue;
    const int d = j == head ? 4 * thickness : 2 * thickness;
    gdImageFilledEllipse(im, ox + static_cast<int>(px[j]), oy + static_cast<int>(py[j]), d, d,
                         color);
  }
}

// Mean depth of frame t of f from the camera (to draw the farther figure first).
double Depth(const PanelCamera& cam, const Frames& f, int t) {
  double s = 0;
  const int J = static_cast<int>(f.cols() / 3);
  for (int j = 0; j < J; ++j) {
    const double q[3] = {f(t, 3 * j) - cam.eye[0], f(t, 3 * j + 1) - cam.eye[1],
                         f(t, 3 * j + 2) - cam.eye[2]};
    s += Dot(q, cam.forward);
  }
  return s / std::max(1, J);
}

int HeadJoint(const Scene& scene) {
  for (int j = 0; j < static_cast<int>(scene.joint_names.size()); ++j) {
    std::string n = scene.joint_names[j];
    std::transform(n.begin(), n.end(), n.begin(), ::tolower);
    if (n == "head") return j;
  }
  return -1;
}

// What every panel of a render shares: the camera, the bones and the head joint.
struct Layout {
  PanelCamera cam;
  std::vector<std::pair<int, int>> bones;
  int head = -1;
};
Layout LayoutFor(const Scene& scene, int w, int h) {
  return {PanelCamera::Fit(scene, w, h), SceneBones(scene), HeadJoint(scene)};
}

// One panel at (ox, oy): floor, leader and follower k (none when k < 0), caption and counter.
void DrawPanel(gdImage* im, const Scene& scene, const Layout& layout, const Palette& pal, int k,
               int t, int ox, int oy, int w, int h, bool captions) {
  const PanelCamera& cam = layout.cam;
  const auto& bones = layout.bones;
  const int head = layout.head;
  const int thickness = std::max(2, w / 110);
  DrawFloor(im, cam, ox, oy, pal.grid);
  struct Item {
    const Frames* f;
    int color;
  };
  std::vector<Item> items = {{&scene.leader, pal.leader}};
  if (k >= 0) items.push_back({&scene.followers[k].frames, pal.followers[k]});
  std::sort(items.begin(), items.end(), [&](const Item& a, const Item& b) {
    return Depth(cam, *a.f, t) > Depth(cam, *b.f, t);
  });
  for (const Item& it : items)
    DrawFigure(im, cam, *it.f, t, bones, head, ox, oy, it.color, thickness);
  gdFontPtr small = gdFontGetSmall();
  const std::string caption = k >= 0 ? scene.followers[k].name : "leader";
  const std::string counter = absl::StrFormat("frame %d/%d", t + 1, scene.num_frames());
  if (captions) {
    Text(im, gdFontGetMediumBold(), ox + 4, oy + 2, caption, k >= 0 ? pal.followers[k] : pal.text);
    if (!scene.title.empty()) Text(im, small, ox + 4, oy + h - small->h - 2, scene.title, pal.text);
  }
  Text(im, small, ox + w - 4 - small->w * static_cast<int>(counter.size()), oy + 2, counter,
       pal.text);
}

absl::StatusOr<std::string> Bytes(void* data, int size, const char* what) {
  if (data == nullptr || size <= 0) {
    return absl::InternalError(absl::StrCat("libgd could not encode the ", what));
  }
  std::string out(static_cast<const char*>(data), static_cast<size_t>(size));
  gdFree(data);
  return out;
}

absl::Status Check(const Scene& scene, const RenderOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  return ValidateScene(scene);
}

}  // namespace

absl::Status RenderOptions::Validate() const {
  auto in = [](int v, int lo, int hi) { return v >= lo && v <= hi; };
  if (!in(panel_width, 64, 2048) || !in(panel_height, 64, 2048)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "render: panels must be 64 to 2048 pixels (are %d x %d)", panel_width, panel_height));
  }
  if (!in(columns, 1, 64)) {
    return absl::InvalidArgumentError(
        absl::StrCat("render: columns must be 1 to 64 (is ", columns, ")"));
  }
  if (!(gif_max_fps > 0 && gif_max_fps <= 100)) {
    return absl::InvalidArgumentError(
        absl::StrCat("render: gif_max_fps must be in (0, 100] (is ", gif_max_fps, ")"));
  }
  return absl::OkStatus();
}

PanelCamera PanelCamera::Fit(const Scene& scene, int width, int height) {
  PanelCamera cam;
  double lead[3], fol[3];
  Mean(scene.leader, lead);
  const Frames& other = scene.followers.empty() ? scene.leader : scene.followers[0].frames;
  Mean(other, fol);
  for (int i = 0; i < 3; ++i) cam.centre[i] = 0.5 * (lead[i] + fol[i]);
  float lowest = std::numeric_limits<float>::infinity();
  auto visit = [&](const Frames& f, auto&& fn) {
    for (int64_t t = 0; t < f.rows(); ++t) {
      for (int64_t j = 0; j < f.cols() / 3; ++j) fn(f(t, 3 * j), f(t, 3 * j + 1), f(t, 3 * j + 2));
    }
  };
  auto all = [&](auto&& fn) {
    visit(scene.leader, fn);
    for (const Figure& f : scene.followers) visit(f.frames, fn);
  };
  all([&](float, float y, float) { lowest = std::min(lowest, y); });
  cam.floor_y = lowest;
  // Look across the line between the two people (horizontal part), from the origin's side.
  double d[3] = {fol[0] - lead[0], 0, fol[2] - lead[2]};
  if (std::sqrt(Dot(d, d)) < 0.1) d[0] = 1, d[2] = 0;
  double n[3] = {-d[2], 0, d[0]};
  Normalize(n);
  if (-cam.centre[0] * n[0] - cam.centre[2] * n[2] < 0) n[0] = -n[0], n[2] = -n[2];
  double extent = 0;
  all([&](float x, float, float z) {
    extent = std::max(extent, std::hypot(x - cam.centre[0], z - cam.centre[2]));
  });
  const double dist = 3.0 + 2.0 * extent;
  const double world_up[3] = {0, 1, 0};
  for (int i = 0; i < 3; ++i) {
    cam.eye[i] =
        cam.centre[i] + dist * (n[i] * std::cos(kElevation) + world_up[i] * std::sin(kElevation));
    cam.forward[i] = cam.centre[i] - cam.eye[i];
  }
  Normalize(cam.forward);
  // right = forward x up, up = right x forward.
  const double* f = cam.forward;
  cam.right[0] = f[1] * world_up[2] - f[2] * world_up[1];
  cam.right[1] = f[2] * world_up[0] - f[0] * world_up[2];
  cam.right[2] = f[0] * world_up[1] - f[1] * world_up[0];
  Normalize(cam.right);
  const double* r = cam.right;
  cam.up[0] = r[1] * f[2] - r[2] * f[1];
  cam.up[1] = r[2] * f[0] - r[0] * f[2];
  cam.up[2] = r[0] * f[1] - r[1] * f[0];
  // Fit the projections (unit scale) of every joint into the panel, inside the text bands.
  double x0 = 1e30, x1 = -1e30, y0 = 1e30, y1 = -1e30;
  all([&](float x, float y, float z) {
    double px, py;
    if (cam.Project(x, y, z, &px, &py)) {
      x0 = std::min(x0, px), x1 = std::max(x1, px), y0 = std::min(y0, py), y1 = std::max(y1, py);
    }
  });
  const double aw = width - 2.0 * kMargin, ah = height - 2.0 * (kMargin + kTextBand);
  cam.scale = std::min(aw / std::max(1e-6, x1 - x0), ah / std::max(1e-6, y1 - y0));
  cam.offset_x = width / 2.0 - cam.scale * (x0 + x1) / 2;
  cam.offset_y = height / 2.0 - cam.scale * (y0 + y1) / 2;
  return cam;
}

bool PanelCamera::Project(float x, float y, float z, double* px, double* py) const {
  const double q[3] = {x - eye[0], y - eye[1], z - eye[2]};
  const double depth = Dot(q, forward);
  if (depth < 0.05) return false;
  *px = offset_x + scale * (Dot(q, right) / depth);
  *py = offset_y - scale * (Dot(q, up) / depth);
  return true;
}

absl::StatusOr<std::string> RenderContactSheet(const Scene& scene, const RenderOptions& options) {
  if (auto s = Check(scene, options); !s.ok()) return s;
  const int w = options.panel_width, h = options.panel_height;
  const int rows = std::max<int>(1, static_cast<int>(scene.followers.size()));
  const int T = scene.num_frames();
  const int cols = std::min(options.columns, T);
  const Layout layout = LayoutFor(scene, w, h);
  ImagePtr im(gdImageCreate(cols * w, rows * h));
  if (!im) return absl::ResourceExhaustedError("render: cannot allocate the image");
  const Palette pal = Allocate(im.get(), scene);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const int t = cols == 1 ? 0 : static_cast<int>(std::lround(c * (T - 1.0) / (cols - 1)));
      DrawPanel(im.get(), scene, layout, pal, scene.followers.empty() ? -1 : r, t, c * w, r * h, w,
                h,
                /*captions=*/c == 0);
    }
    gdImageSetThickness(im.get(), 1);
    for (int c = 1; c < cols; ++c)
      gdImageLine(im.get(), c * w, r * h, c * w, (r + 1) * h - 1, pal.grid);
    if (r > 0) gdImageLine(im.get(), 0, r * h, cols * w - 1, r * h, pal.text);
  }
  int size = 0;
  void* data = gdImagePngPtr(im.get(), &size);
  return Bytes(data, size, "PNG");
}

absl::StatusOr<std::string> RenderGif(const Scene& scene, const RenderOptions& options) {
  if (auto s = Check(scene, options); !s.ok()) return s;
  const int w = options.panel_width, h = options.panel_height;
  const int panels = std::max<int>(1, static_cast<int>(scene.followers.size()));
  const int stride =
      std::max(1, static_cast<int>(std::ceil(scene.fps / options.gif_max_fps - 1e-9)));
  const int delay = std::max(2, static_cast<int>(std::lround(100.0 * stride / scene.fps)));
  const Layout layout = LayoutFor(scene, w, h);
  std::string out;
  ImagePtr prev;
  int size = 0;
  for (int t = 0; t < scene.num_frames(); t += stride) {
    ImagePtr im(gdImageCreate(panels * w, h));
    if (!im) return absl::ResourceExhaustedError("render: cannot allocate the image");
    const Palette pal = Allocate(im.get(), scene);
    for (int k = 0; k < panels; ++k) {
      DrawPanel(im.get(), scene, layout, pal, scene.followers.empty() ? -1 : k, t, k * w, 0, w, h,
                /*captions=*/true);
      if (k > 0) gdImageLine(im.get(), k * w, 0, k * w, h - 1, pal.grid);
    }
    if (t == 0) {
      void* begin = gdImageGifAnimBeginPtr(im.get(), &size, /*GlobalCM=*/1, /*Loops=*/0);
      auto b = Bytes(begin, size, "GIF header");
      if (!b.ok()) return b.status();
      out += *b;
    }
    void* frame = gdImageGifAnimAddPtr(im.get(), &size, /*LocalCM=*/0, 0, 0, delay, gdDisposalNone,
                                       prev.get());
    auto f = Bytes(frame, size, "GIF frame");
    if (!f.ok()) return f.status();
    out += *f;
    prev = std::move(im);
  }
  void* end = gdImageGifAnimEndPtr(&size);
  auto e = Bytes(end, size, "GIF trailer");
  if (!e.ok()) return e.status();
  out += *e;
  return out;
}

}  // namespace mixmatch::viz
