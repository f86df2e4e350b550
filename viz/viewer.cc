#include "viz/viewer.h"

#include <cmath>
#include <cstddef>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/string_view.h"
#include "model/data/bvh_writer.h"
#include "model/data/skeleton.h"

// viz/web/viewer.html and the esbuild bundle of viz/web/viewer.js, linked in by assets.S
// (the bundle is empty when the build had no node_modules).
extern "C" {
extern const char mixmatch_viz_viewer_html[];
extern const char mixmatch_viz_viewer_html_end[];
extern const char mixmatch_viz_viewer_js[];
extern const char mixmatch_viz_viewer_js_end[];
extern const char mixmatch_viz_live_html[];
extern const char mixmatch_viz_live_html_end[];
extern const char mixmatch_viz_live_js[];
extern const char mixmatch_viz_live_js_end[];
}

namespace mixmatch::viz {
namespace {

absl::string_view Asset(const char* begin, const char* end) {
  return absl::string_view(begin, static_cast<size_t>(end - begin));
}

std::string Hex(const Rgb& c) { return absl::StrFormat("#%02x%02x%02x", c[0], c[1], c[2]); }

// A JSON string literal.
std::string Quote(absl::string_view s) {
  std::string out = "\"";
  for (unsigned char ch : s) {
    switch (ch) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\t':
        out += "\\t";
        break;
      default:
        if (ch < 0x20) {
          absl::StrAppendFormat(&out, "\\u%04x", ch);
        } else {
          out += static_cast<char>(ch);
        }
    }
  }
  return out + "\"";
}

void AppendFrames(std::string* out, const Frames& f) {
  *out += "[";
  for (int64_t i = 0; i < f.size(); ++i) {
    if (i > 0) *out += ",";
    const float v = f.data()[i];
    const float r = std::round(v * 1000.f) / 1000.f;
    absl::StrAppendFormat(out, "%g", r == 0 ? 0.f : r);
  }
  *out += "]";
}

}  // namespace

bool ViewerAvailable() {
  return !Asset(mixmatch_viz_viewer_js, mixmatch_viz_viewer_js_end).empty();
}

std::string SceneJson(const Scene& scene) {
  std::string out = "{\"title\":" + Quote(scene.title);
  absl::StrAppendFormat(&out, ",\"fps\":%g,\"frames\":%d,\"joints\":[", scene.fps,
                        scene.num_frames());
  for (int j = 0; j < scene.num_joints(); ++j) {
    if (j > 0) out += ",";
    out += Quote(j < static_cast<int>(scene.joint_names.size()) ? scene.joint_names[j]
                                                                : absl::StrCat("J", j));
  }
  out += "],\"bones\":[";
  bool first = true;
  for (auto [c, p] : SceneBones(scene)) {
    absl::StrAppendFormat(&out, "%s[%d,%d]", first ? "" : ",", c, p);
    first = false;
  }
  out += "],\"leader_color\":" + Quote(Hex(kLeaderColor)) + ",\"leader\":";
  AppendFrames(&out, scene.leader);
  out += ",\"followers\":[";
  for (size_t k = 0; k < scene.followers.size(); ++k) {
    const Figure& f = scene.followers[k];
    out += absl::StrCat(k > 0 ? "," : "", "{\"name\":", Quote(f.name),
                        ",\"color\":", Quote(Hex(f.color)), ",\"frames\":");
    AppendFrames(&out, f.frames);
    // The follower as an animated skeleton for download (rigs out), when it has bones.
    std::vector<int> parents = scene.parents;
    if (parents.empty() && scene.joint_names == Skeleton::Sbu15().joint_names()) {
      parents = Skeleton::Sbu15().parents();
    }
    if (!parents.empty()) {
      BvhWriteOptions o;
      o.fps = scene.fps;
      if (auto bvh = FormatBvh(scene.joint_names, parents, f.frames, o); bvh.ok()) {
        out += ",\"bvh\":" + Quote(*bvh);
      }
    }
    out += "}";
  }
  out += "]}";
  return absl::StrReplaceAll(out, {{"</", "<\\/"}});
}

absl::StatusOr<std::string> ViewerHtml(const Scene& scene) {
  if (auto s = ValidateScene(scene); !s.ok()) return s;
  if (!ViewerAvailable()) {
    return absl::FailedPreconditionError(
        "this build has no viewer script: install viz/web's npm packages (scripts/install-deps.sh "
        "does) and rebuild");
  }
  const absl::string_view html = Asset(mixmatch_viz_viewer_html, mixmatch_viz_viewer_html_end);
  const absl::string_view js = Asset(mixmatch_viz_viewer_js, mixmatch_viz_viewer_js_end);
  const size_t at_json = html.find("@SCENE_JSON@"), at_js = html.find("@VIEWER_JS@");
  if (at_json == absl::string_view::npos || at_js == absl::string_view::npos || at_json > at_js) {
    return absl::InternalError("viewer template without its @SCENE_JSON@ / @VIEWER_JS@ marks");
  }
  constexpr size_t kJsonMark = sizeof("@SCENE_JSON@") - 1, kJsMark = sizeof("@VIEWER_JS@") - 1;
  return absl::StrCat(html.substr(0, at_json), SceneJson(scene),
                      html.substr(at_json + kJsonMark, at_js - at_json - kJsonMark), js,
                      html.substr(at_js + kJsMark));
}

absl::StatusOr<std::string> LivePageHtml() {
  const absl::string_view js = Asset(mixmatch_viz_live_js, mixmatch_viz_live_js_end);
  if (js.empty()) {
    return absl::FailedPreconditionError(
        "this build has no live page script: install viz/web's npm packages "
        "(scripts/install-deps.sh does) and rebuild");
  }
  const absl::string_view html = Asset(mixmatch_viz_live_html, mixmatch_viz_live_html_end);
  const size_t at = html.find("@LIVE_JS@");
  if (at == absl::string_view::npos)
    return absl::InternalError("live page template without @LIVE_JS@");
  return absl::StrCat(html.substr(0, at), js, html.substr(at + sizeof("@LIVE_JS@") - 1));
}

}  // namespace mixmatch::viz
