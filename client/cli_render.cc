// `mixmatch render`: motion files to pictures and viewer pages (viz/), without a server; and
// the picture outputs of `generate` and `stream`.
#include <filesystem>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/cli_internal.h"
#include "model/data/bvh_writer.h"
#include "model/data/gltf_writer.h"
#include "model/data/joint_map.h"
#include "model/data/skeleton.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "viz/write.h"

namespace mixmatch::client::cli {

const char kRenderUsage[] =
    "usage: mixmatch render --in FILE[,FILE...] --out OUT.png|OUT.gif|OUT.html\n"
    "                       [--names N1,N2,...] [--title TEXT] [--size WxH] [--columns C]\n"
    "  Draws the leader of the first file and the follower of every file (one panel each,\n"
    "  beside its own copy of the leader; the files must share the leader): .png a contact\n"
    "  sheet (a row per follower, C frames from first to last, default 8), .gif an animation\n"
    "  (panels side by side, at most 25 frames/s), .html the 3D viewer page (offline; orbit,\n"
    "  scrub, play, speed). --names captions the panels (default the file names; a name that\n"
    "  starts with \"real\" is drawn green as a recorded follower, others orange); --size is\n"
    "  one panel in pixels (default 320x320). Input flags as for generate (--bvh-scale,\n"
    "  --sbu-leader, --in-fps).\n";

const char kConvertUsage[] =
    "usage: mixmatch convert --in FILE --out FILE [--person leader|follower] [--joint-map M]\n"
    "  Rewrites a motion file in the format of --out's extension (.txt, .csv, .json, .bvh,\n"
    "  .glb), without a server. .bvh and .glb (glTF binary: skin, stick-figure mesh,\n"
    "  animation) hold one person as an animated skeleton (--person, default the\n"
    "  follower when the file has one); the others hold both. --joint-map NAME|FILE puts the\n"
    "  joints on the SBU 15-joint skeleton of the models first (rigs in, e.g. cmu, mixamo,\n"
    "  smpl). Input flags as for generate (--bvh-scale, --sbu-leader, --in-fps).\n";

bool IsPictureOut(const std::string& path) { return viz::IsPicturePath(path); }

bool IsGlbPath(const std::string& path) {
  return absl::EndsWith(absl::AsciiStrToLower(path), ".glb");
}

SkeletonOut LeaderSkeleton(const Invocation& inv, const MotionClip& leader_file,
                           const std::vector<std::string>& model_joints) {
  SkeletonOut out;
  out.names = model_joints;
  const JointMap* map = inv.map() != nullptr ? inv.map() : DetectJointMap(leader_file.joint_names);
  if (map != nullptr) {
    for (size_t j = 0; j < model_joints.size(); ++j) {
      for (const auto& [target, sources] : map->joints) {
        if (target == model_joints[j] && sources.size() == 1) {
          // The file's own spelling of the source joint.
          const int k = FindRigJoint(leader_file.joint_names, sources[0]);
          if (k >= 0) out.names[j] = leader_file.joint_names[k];
        }
      }
    }
  }
  const bool bvh =
      MotionFormatForPath(inv.get("in")).value_or(MotionFormat::kJson) == MotionFormat::kBvh;
  double scale = 0;
  if (bvh && inv.has("bvh-scale")) {
    (void)absl::SimpleAtod(inv.get("bvh-scale"), &scale);
  } else if (bvh && map != nullptr) {
    scale = map->metres_per_unit;
  }
  if (scale > 0) out.units_per_metre = 1 / scale;
  return out;
}

absl::Status WriteMotionOut(const std::string& path, const MotionClip& motion,
                            const SkeletonOut* skeleton) {
  const std::vector<std::string>& names =
      skeleton != nullptr ? skeleton->names : motion.joint_names;
  if (IsGlbPath(path)) {
    auto bytes = FormatGlb(names, motion.parents, motion.follower, motion.fps > 0 ? motion.fps : 15,
                           motion.joint_names);
    if (!bytes.ok())
      return absl::InvalidArgumentError(absl::StrCat(path, ": ", bytes.status().message()));
    return WriteFileAtomic(path, *bytes);
  }
  auto format = MotionFormatForPath(path);
  if (!format.ok()) return format.status();
  if (*format != MotionFormat::kBvh) return WriteMotionFile(path, motion);
  BvhWriteOptions o;
  o.fps = motion.fps > 0 ? motion.fps : 15;
  if (skeleton != nullptr) o.units_per_metre = skeleton->units_per_metre;
  o.pose_names = motion.joint_names;
  auto text = FormatBvh(names, motion.parents, motion.follower, o);
  if (!text.ok())
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", text.status().message()));
  return WriteFileAtomic(path, *text);
}

namespace {

viz::Rgb ColorFor(const std::string& name) {
  return absl::StartsWith(absl::AsciiStrToLower(name), "real") ? viz::kRealFollowerColor
                                                               : viz::kFollowerColor;
}

}  // namespace

absl::Status WriteMotionPicture(const std::string& path, const MotionClip& motion,
                                const Frames* real, const std::string& label) {
  std::vector<viz::NamedClip> clips;
  if (real != nullptr) {
    MotionClip r = motion;
    r.follower = *real;
    clips.push_back({"real", std::move(r), viz::kRealFollowerColor});
  }
  clips.push_back({absl::StrCat("generated: ", label), motion, viz::kFollowerColor});
  auto scene = viz::SceneFromClips(clips, label);
  if (!scene.ok()) return scene.status();
  return viz::WritePicture(path, *scene);
}

int RunRender(Invocation& inv) {
  for (const char* f : {"in", "out"}) {
    if (inv.get(f).empty()) return Usage(inv, absl::StrCat("render needs --", f));
  }
  if (!viz::IsPicturePath(inv.get("out"))) {
    return Usage(inv, "--out must end in .png, .gif or .html");
  }
  viz::RenderOptions o;
  if (inv.has("size")) {
    std::vector<std::string> wh = absl::StrSplit(inv.get("size"), 'x');
    if (wh.size() != 2 || !absl::SimpleAtoi(wh[0], &o.panel_width) ||
        !absl::SimpleAtoi(wh[1], &o.panel_height)) {
      return Usage(inv, "--size must be WIDTHxHEIGHT in pixels, e.g. 320x320");
    }
  }
  if (inv.has("columns") && !absl::SimpleAtoi(inv.get("columns"), &o.columns)) {
    return Usage(inv, "--columns must be an integer");
  }
  if (auto s = o.Validate(); !s.ok()) return Usage(inv, std::string(s.message()));
  const std::vector<std::string> files = absl::StrSplit(inv.get("in"), ',', absl::SkipEmpty());
  std::vector<std::string> names;
  if (inv.has("names")) names = absl::StrSplit(inv.get("names"), ',');
  if (!names.empty() && names.size() != files.size()) {
    return Usage(inv,
                 absl::StrFormat("--names has %d names for %d files", names.size(), files.size()));
  }
  std::vector<viz::NamedClip> clips;
  for (size_t i = 0; i < files.size(); ++i) {
    int code = 0;
    MotionClip clip;
    if (!ReadInput(inv, files[i], &clip, &code)) return code;
    const std::string name =
        names.empty() ? std::filesystem::path(files[i]).filename().string() : names[i];
    clips.push_back({name, std::move(clip), ColorFor(name)});
  }
  auto scene = viz::SceneFromClips(clips, inv.get("title"));
  if (!scene.ok()) return FailFile(inv, scene.status());
  if (auto s = viz::WritePicture(inv.get("out"), *scene, o); !s.ok()) {
    return FailPicture(inv, s);
  }
  if (inv.json) {
    Json j = Json::Object();
    j.set("out", inv.get("out"));
    j.set("frames", static_cast<int64_t>(scene->num_frames()));
    j.set("panels", static_cast<int64_t>(std::max<size_t>(1, scene->followers.size())));
    *inv.out << j.Dump() << "\n";
  } else {
    *inv.out << absl::StrFormat("wrote %s: %d frames, %d panel(s)\n", inv.get("out"),
                                scene->num_frames(),
                                std::max<int>(1, static_cast<int>(scene->followers.size())));
  }
  return kExitOk;
}

int RunConvert(Invocation& inv) {
  for (const char* f : {"in", "out"}) {
    if (inv.get(f).empty()) return Usage(inv, absl::StrCat("convert needs --", f));
  }
  auto format = MotionFormatForPath(inv.get("out"));
  const bool glb = IsGlbPath(inv.get("out"));
  if (!format.ok() && !glb) return Usage(inv, "--out must end in .txt, .csv, .json, .bvh or .glb");
  const std::string person = inv.get("person", "");
  if (!person.empty() && person != "leader" && person != "follower") {
    return Usage(inv, "--person must be leader or follower");
  }
  int code = 0;
  MotionClip clip;
  if (!ReadInput(inv, inv.get("in"), &clip, &code)) return code;
  if (inv.map() != nullptr) {
    const Skeleton& sbu = Skeleton::Sbu15();
    auto l = MapJoints(clip.leader, clip.joint_names, sbu.joint_names(), inv.map(), inv.get("in"));
    if (!l.ok()) return FailFile(inv, l.status());
    if (clip.has_follower()) {
      auto f =
          MapJoints(clip.follower, clip.joint_names, sbu.joint_names(), inv.map(), inv.get("in"));
      if (!f.ok()) return FailFile(inv, f.status());
      clip.follower = std::move(f->frames);
    }
    clip.leader = std::move(l->frames);
    clip.joint_names = sbu.joint_names();
    clip.parents = sbu.parents();
  }
  if (glb || *format == MotionFormat::kBvh) {
    if (clip.parents.empty()) {
      return FailFile(
          inv, absl::InvalidArgumentError(inv.get("in") +
                                          ": no joint hierarchy to write a skeleton from (give "
                                          "--joint-map to use the SBU skeleton's)"));
    }
    if (person == "follower" && !clip.has_follower()) {
      return FailFile(inv, absl::InvalidArgumentError(inv.get("in") + ": has no follower"));
    }
    if (person == "leader" || !clip.has_follower()) clip.follower = clip.leader;
  }
  if (auto s = WriteMotionOut(inv.get("out"), clip); !s.ok()) return FailFile(inv, s);
  *inv.out << absl::StrFormat("wrote %s: %d frames, %d joints\n", inv.get("out"), clip.num_frames(),
                              clip.num_joints());
  return kExitOk;
}

}  // namespace mixmatch::client::cli
