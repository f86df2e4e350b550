#include "client/cli.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "client/bench.h"
#include "client/cli_internal.h"
#include "google/protobuf/util/json_util.h"
#include "model/data/motion_io.h"
#include "model/data/normalize.h"
#include "model/data/scene_reader.h"
#include "model/data/skeleton.h"
#include "model/data/synthetic.h"
#include "model/eval/motion_quality.h"
#include "model/util/command_line.h"
#include "model/util/file.h"

namespace mixmatch::client {
namespace cli {
namespace {

constexpr char kUsage[] =
    "usage: mixmatch [global flags] COMMAND [flags]\n"
    "\n"
    "commands:\n"
    "  health [--service NAME]        the serving status; exit 0 only when SERVING\n"
    "  models                         every model version the server hosts\n"
    "  model NAME [--version V]       one model: skeleton, classes, rates, card\n"
    "  generate --model M [--version V] (--label L | --label-vector V) --in FILE --out FILE\n"
    "           [--leader-rig] [--follower-start X,Y,Z]\n"
    "                                 (--leader-rig: the follower in the leader's proportions\n"
    "                                 and, in .bvh / .glb, its rig's joint names and unit)\n"
    "                                 the follower of a whole leader motion (unary Generate);\n"
    "                                 the leader is resampled to the model's rate and the\n"
    "                                 follower back to the file's\n"
    "  stream --model M [--version V] (--label L | --label-vector V) --in FILE [--out FILE]\n"
    "         [--fps F] [--realtime] [--resample forecast|interpolate|extrapolate]\n"
    "         [--rig LENGTHS] [--deadline D] [--resume-every N] [--follower-start X,Y,Z]\n"
    "                                 replays the leader through StreamReaction at F frames/s\n"
    "                                 (default: the file's rate; the file is resampled to F),\n"
    "                                 paced in real time with --realtime; prints frames,\n"
    "                                 dropped frames and latency p50/p95/p99/max; a stream\n"
    "                                 broken by a draining or lost server is resumed from the\n"
    "                                 server's resume point every N frames (default 90; 0: off)\n"
    "  bench --streams N --fps F --duration D [--warmup D] [--model M] [--label L]\n"
    "        [--in FILE] [--connections C] [--resample forecast|interpolate|extrapolate]\n"
    "        [--pace-tick D] [--threads T] [--engine grpc|http2] [--stagger D] [--trace F]\n"
    "        [--resume-every N] [--follower-start X,Y,Z]\n"
    "                                 N concurrent streams paced in real time: end-to-end\n"
    "                                 latency, frames sent/received/dropped, achieved rate;\n"
    "                                 --stagger: the streams start over D (default 1s, cut\n"
    "                                 to --warmup), as independent clients do; 0: all at\n"
    "                                 once, in lockstep (their model steps fall together);\n"
    "                                 --trace FILE: a line per measured answer (stream, seq,\n"
    "                                 send lag, end-to-end and server latency, us; TSV);\n"
    "                                 --pace-tick: a worker wakes at most once per D (default\n"
    "                                 0: once per frame), latency still counts from due times;\n"
    "                                 --threads: worker threads (default 2); --engine: gRPC's\n"
    "                                 C++ async API (grpc, default) or a lean HTTP/2 client\n"
    "                                 speaking the same protocol, cheaper per frame (half\n"
    "                                 with --pace-tick 250us; http2: plaintext host:port only);\n"
    "                                 --resume-every N: streams resume as stream's do (default\n"
    "                                 0: off; grpc engine), counting resumes, frames lost, the\n"
    "                                 longest gap and the joint jump at the seams\n"
    "  augment submit|status|watch|cancel|fetch ...   augmentation jobs (mixmatch augment --help)\n"
    "  render --in FILE[,FILE...] --out OUT.png|.gif|.html   pictures and the 3D viewer page of\n"
    "                                 motion files, no server needed (mixmatch render --help)\n"
    "  convert --in FILE --out FILE   a motion file to .txt, .csv, .json or .bvh (an animated\n"
    "                                 skeleton), rigs mapped with --joint-map (convert --help)\n"
    "\n"
    "global flags (before or after the command):\n"
    "  --server HOST:PORT   default localhost:50051\n"
    "  --timeout D          deadline of each unary call attempt (default 10s; seconds or 1m30s)\n"
    "  --retries K          attempts of a unary call while the server is UNAVAILABLE, with\n"
    "                       exponential backoff from 100 ms (default 5; 1 = no retry)\n"
    "  --token T            bearer token (authorization metadata)\n"
    "  --tls-ca FILE        TLS, trusting this CA (PEM); default plaintext\n"
    "  --lb round_robin     spread calls (streams) over every address the server name\n"
    "                       resolves to (dns:///NAME:PORT, ipv4:A:P,B:P); default pick_first\n"
    "  --json               machine-readable output on stdout (one JSON object)\n"
    "\n"
    "labels: --label takes class names of the model, case-insensitive, a unique prefix is\n"
    "  enough (kick, push, hug, shake=1,hug=1, punch=1,push=-1); --label-vector N numbers in\n"
    "  the model's class order (0,0,1,1,0,0). Unknown names list the valid ones.\n"
    "motion files (by extension): .txt SBU text (one or two persons, raw SBU units), .csv\n"
    "  (frame,joint,x,y,z or frame,person,joint,x,y,z; metres), .json (\"leader\" [and\n"
    "  \"follower\"] frames, metres), .bvh (--bvh-scale S, e.g. 0.01 for cm), .glb/.gltf/\n"
    "  .fbx/.dae animated scenes (input, through assimp; --bvh-scale scales them too).\n"
    "  Two-person SBU input: --sbu-leader A|B|auto (default auto: the leader rule).\n"
    "  Rigs in: joints are matched by the model's names, else through a built-in joint map\n"
    "  (cmu, biovision, mixamo, unity, smpl, smplx; found from the names) or --joint-map\n"
    "  NAME|FILE (lines TARGET = SOURCE..., client/README.md).\n"
    "rigs: --rig L0,L1,... (generate, stream) gives the follower's J bone lengths in metres\n"
    "  (entry j: joint j's parent to joint j; 0 for the root); default the model's bones.\n"
    "follower start: a model that faces the follower (`model` shows \"needs the follower's\n"
    "  start\") is told where the follower's root stands at the first frame: --follower-start\n"
    "  X,Y,Z (metres, the input's coordinates; generate, stream, bench, augment --upload),\n"
    "  else the input's own follower, else 1 m in front of the leader's first frame.\n"
    "\n"
    "exit codes:\n"
    "  0 ok                     1 other failure            2 usage (flags, label names)\n"
    "  3 health: not SERVING    4 input/output file error  5 server unavailable or deadline\n"
    "  6 request rejected by the server (INVALID_ARGUMENT, NOT_FOUND, FAILED_PRECONDITION,\n"
    "    RESOURCE_EXHAUSTED, ALREADY_EXISTS)               7 unauthenticated / permission denied\n"
    "  8 augment: the job failed or was cancelled          9 stream/bench: frames dropped or\n"
    "    unanswered, or streams failed\n";

const std::set<std::string>& GlobalFlags() {
  static const std::set<std::string> k = {"server", "timeout", "retries", "token",
                                          "tls-ca", "lb",      "json",    "help"};
  return k;
}

const std::map<std::string, std::set<std::string>>& CommandFlags() {
  static const std::map<std::string, std::set<std::string>> k = {
      {"health", {"service"}},
      {"models", {}},
      {"render",
       {"in", "out", "names", "title", "size", "columns", "bvh-scale", "sbu-leader", "in-fps",
        "joint-map"}},
      {"convert", {"in", "out", "person", "bvh-scale", "sbu-leader", "in-fps", "joint-map"}},
      {"model", {"version"}},
      {"generate",
       {"model", "version", "label", "label-vector", "in", "out", "bvh-scale", "sbu-leader",
        "in-fps", "rig", "joint-map", "leader-rig", "follower-start"}},
      {"stream",
       {"model", "version", "label", "label-vector", "in", "out", "fps", "realtime", "resample",
        "deadline", "bvh-scale", "sbu-leader", "in-fps", "rig", "joint-map", "resume-every",
        "follower-start"}},
      {"bench",
       {"model",      "version",   "label",        "label-vector",  "in",       "streams",
        "fps",        "duration",  "warmup",       "connections",   "resample", "bvh-scale",
        "sbu-leader", "in-fps",    "pace-tick",    "threads",       "stagger",  "trace",
        "engine",     "joint-map", "resume-every", "follower-start"}},
      {"augment",
       {"model",    "version",   "label",      "label-vector", "count",     "per-class",
        "sbu-path", "split",     "fold",       "part",         "any-class", "upload",
        "seed",     "format",    "request-id", "label-jitter", "mirror",    "time-warp",
        "noise",    "watch",     "out",        "offset",       "limit",     "state",
        "deadline", "bvh-scale", "sbu-leader", "in-fps",       "joint-map", "follower-start"}},
  };
  return k;
}

const std::set<std::string>& Switches() {
  static const std::set<std::string> k = {"realtime",  "help",  "json",
                                          "any-class", "watch", "leader-rig"};
  return k;
}

const char* StatusName(HealthStatus s) {
  switch (s) {
    case grpc::health::v1::HealthCheckResponse::SERVING:
      return "SERVING";
    case grpc::health::v1::HealthCheckResponse::NOT_SERVING:
      return "NOT_SERVING";
    case grpc::health::v1::HealthCheckResponse::SERVICE_UNKNOWN:
      return "SERVICE_UNKNOWN";
    default:
      return "UNKNOWN";
  }
}

std::string ProtoJson(const google::protobuf::Message& m) {
  google::protobuf::util::JsonPrintOptions o;
  o.preserve_proto_field_names = true;
  o.always_print_primitive_fields = true;
  std::string s;
  (void)google::protobuf::util::MessageToJsonString(m, &s, o);
  return s;
}

std::vector<std::string> Names(const google::protobuf::RepeatedPtrField<std::string>& r) {
  return std::vector<std::string>(r.begin(), r.end());
}

// --label or --label-vector against the model's classes. On failure writes the error and sets
// *code.
bool LabelFor(const Invocation& inv, const pb::ModelDescription& m, pb::Label* label, int* code) {
  const bool names = inv.has("label"), vector = inv.has("label-vector");
  if (names == vector) {
    *code =
        Usage(inv, absl::StrCat(inv.command, " needs exactly one of --label and --label-vector"));
    return false;
  }
  auto l = names ? ResolveLabel(inv.get("label"), Names(m.class_names()))
                 : LabelFromVector(inv.get("label-vector"), m.class_names_size());
  if (!l.ok()) {
    *code = Usage(inv, std::string(l.status().message()));
    return false;
  }
  *label = *std::move(l);
  return true;
}

bool ParseResample(const Invocation& inv, pb::ResampleMode def, pb::ResampleMode* mode, int* code) {
  const std::string r = inv.get("resample");
  if (r.empty()) {
    *mode = def;
  } else if (r == "forecast") {
    *mode = pb::RESAMPLE_FORECAST;
  } else if (r == "interpolate") {
    *mode = pb::RESAMPLE_INTERPOLATE;
  } else if (r == "extrapolate") {
    *mode = pb::RESAMPLE_EXTRAPOLATE;
  } else {
    *code = Usage(inv, "--resample must be forecast, interpolate or extrapolate");
    return false;
  }
  return true;
}

// --rig: comma-separated bone lengths (metres) into a Rig; empty flag, empty rig. The server
// checks the count and values (INVALID_ARGUMENT "rig.bone_lengths[j]").
bool ParseRig(const Invocation& inv, pb::Rig* rig, int* code) {
  rig->clear_bone_lengths();
  if (!inv.has("rig")) return true;
  for (absl::string_view part : absl::StrSplit(inv.get("rig"), ',')) {
    float v = 0;
    if (!absl::SimpleAtof(absl::StripAsciiWhitespace(part), &v)) {
      *code = Usage(inv, absl::StrCat("--rig: \"", part, "\" is not a number"));
      return false;
    }
    rig->add_bone_lengths(v);
  }
  return true;
}

// Pads or trims to T rows (holding the last row).
Frames ToRows(const Frames& f, Eigen::Index T) {
  Frames out(T, f.cols());
  for (Eigen::Index t = 0; t < T; ++t) out.row(t) = f.row(std::min(t, f.rows() - 1));
  return out;
}

int Health(Invocation& inv) {
  auto s = inv.client->Health(inv.get("service"));
  if (!s.ok()) return Fail(inv, s.status());
  if (inv.json) {
    Json j = Json::Object();
    j.set("status", StatusName(*s));
    *inv.out << j.Dump() << "\n";
  } else {
    *inv.out << StatusName(*s) << "\n";
  }
  return *s == grpc::health::v1::HealthCheckResponse::SERVING ? kExitOk : kExitNotServing;
}

int Models(Invocation& inv) {
  auto list = inv.client->ListModels();
  if (!list.ok()) return Fail(inv, list.status());
  if (inv.json) {
    *inv.out << ProtoJson(*list) << "\n";
    return kExitOk;
  }
  for (const pb::ModelDescription& m : list->models()) {
    *inv.out << absl::StrFormat("%s/%s%s  %s  %g fps  window %d  lookahead %d  classes %s\n",
                                m.name(), m.version(), m.is_default() ? " (default)" : "",
                                m.variant() == pb::VARIANT_ONLINE ? "online" : "offline",
                                m.native_fps(), m.window(), m.lookahead(),
                                absl::StrJoin(m.class_names(), ","));
  }
  return kExitOk;
}

int Model(Invocation& inv) {
  if (inv.words.size() != 1) return Usage(inv, "model needs one NAME");
  auto m = inv.client->Describe(inv.words[0], inv.get("version"));
  if (!m.ok()) return Fail(inv, m.status());
  if (inv.json) {
    *inv.out << ProtoJson(*m) << "\n";
    return kExitOk;
  }
  std::ostream& o = *inv.out;
  o << absl::StrFormat("%s/%s%s  (versions %s)\n", m->name(), m->version(),
                       m->is_default() ? " (default)" : "", absl::StrJoin(m->versions(), ", "));
  o << absl::StrFormat("variant %s%s, %g fps, window %d, lookahead %d, units %s\n",
                       m->variant() == pb::VARIANT_ONLINE ? "online" : "offline",
                       m->streamable() ? " (streams)" : "", m->native_fps(), m->window(),
                       m->lookahead(), m->units());
  o << absl::StrFormat("heading %s%s\n", m->heading(),
                       !m->needs_follower_start()      ? ""
                       : m->starts_at_follower_start() ? " (needs the follower's start position; "
                                                         "the follower starts there)"
                                                       : " (needs the follower's start position)");
  o << "classes: " << absl::StrJoin(m->class_names(), ", ") << "\n";
  o << absl::StrFormat("skeleton %s, %d joints: %s\n", m->skeleton().name(),
                       m->skeleton().joint_names_size(),
                       absl::StrJoin(m->skeleton().joint_names(), ", "));
  std::vector<std::string> parts;
  for (const pb::BodyPart& p : m->skeleton().parts()) parts.push_back(p.name());
  if (!parts.empty()) o << "body parts: " << absl::StrJoin(parts, ", ") << "\n";
  o << "checkpoint: " << m->checkpoint() << "\n";
  if (!m->card().empty()) o << "\n" << m->card() << (m->card().back() == '\n' ? "" : "\n");
  return kExitOk;
}

// The follower start a command sent (FollowerStartFor), for its summary.
std::string StartLine(const pb::Point& p, const std::string& how) {
  return absl::StrFormat("follower start (%.3f, %.3f, %.3f) m: %s\n", p.x(), p.y(), p.z(), how);
}
Json StartJson(const pb::Point& p, const std::string& how) {
  Json j = Json::Object();
  j.set("metres", NumberArray({p.x(), p.y(), p.z()}));
  j.set("from", how);
  return j;
}

int Generate(Invocation& inv) {
  for (const char* f : {"model", "in", "out"}) {
    if (inv.get(f).empty()) return Usage(inv, absl::StrCat("generate needs --", f));
  }
  if (auto f = MotionFormatForPath(inv.get("out"));
      !IsPictureOut(inv.get("out")) && !IsGlbPath(inv.get("out")) && !f.ok()) {
    return Usage(inv, "--out must end in .txt, .csv, .json, .bvh, .glb, .png, .gif or .html");
  }
  int code = 0;
  MotionClip clip;
  if (!ReadInput(inv, inv.get("in"), &clip, &code)) return code;
  auto m = inv.client->Describe(inv.get("model"), inv.get("version"));
  if (!m.ok()) return Fail(inv, m.status());
  pb::Label label;
  if (!LabelFor(inv, *m, &label, &code)) return code;
  auto leader = MatchJoints(clip.leader, clip.joint_names, Names(m->skeleton().joint_names()),
                            inv.get("in"), inv.map());
  if (!leader.ok()) return FailFile(inv, leader.status());
  const double native = m->native_fps() > 0 ? m->native_fps() : 15;
  const double in_fps = clip.fps > 0 ? clip.fps : native;
  if (!ResampledFits(inv, leader->rows(), in_fps, native, &code)) return code;
  const Frames at_native = ResampleFrames(*leader, in_fps, native);
  pb::ModelRef ref;
  ref.set_name(m->name());
  ref.set_version(inv.get("version"));
  pb::Rig rig;
  if (!ParseRig(inv, &rig, &code)) return code;
  // --leader-rig: the follower gets the leader's proportions (its median bone lengths) and, in
  // a .bvh or .glb, the names and unit of the leader's rig.
  SkeletonOut as_leader;
  if (inv.has("leader-rig")) {
    if (inv.has("rig")) return Usage(inv, "--leader-rig and --rig exclude each other");
    std::vector<int> parents(m->skeleton().parents().begin(), m->skeleton().parents().end());
    for (int j = 0; j < static_cast<int>(parents.size()); ++j) {
      std::vector<float> len;
      for (Eigen::Index t = 0; t < leader->rows() && parents[j] >= 0; ++t) {
        len.push_back(
            (leader->row(t).segment(3 * j, 3) - leader->row(t).segment(3 * parents[j], 3)).norm());
      }
      std::nth_element(len.begin(), len.begin() + len.size() / 2, len.end());
      rig.add_bone_lengths(len.empty() ? 0.f : len[len.size() / 2]);
    }
    as_leader = LeaderSkeleton(inv, clip, Names(m->skeleton().joint_names()));
  }
  std::optional<pb::Point> start;
  std::string start_how;
  if (!FollowerStartFor(inv, *m, clip, inv.get("in"), *leader, &start, &start_how, &code)) {
    return code;
  }
  auto g = inv.client->Generate(ref, label, ToPoseFrames(at_native), rig, start);
  if (!g.ok()) return Fail(inv, g.status());
  MotionClip result;
  result.joint_names = Names(m->skeleton().joint_names());
  result.parents.assign(m->skeleton().parents().begin(), m->skeleton().parents().end());
  result.fps = in_fps;
  result.leader = *leader;
  result.follower = ToRows(ResampleFrames(ToFrames(g->follower), native, in_fps), leader->rows());
  const std::string label_text = inv.has("label") ? inv.get("label") : inv.get("label-vector");
  if (IsPictureOut(inv.get("out"))) {
    // The file's own follower, when it has one, as the real panel beside the generated one.
    absl::StatusOr<Frames> real = absl::NotFoundError("no follower");
    if (clip.has_follower()) {
      real = MatchJoints(clip.follower, clip.joint_names, result.joint_names, inv.get("in"),
                         inv.map());
    }
    if (auto s =
            WriteMotionPicture(inv.get("out"), result, real.ok() ? &*real : nullptr, label_text);
        !s.ok()) {
      return FailPicture(inv, s);
    }
  } else if (auto s = WriteMotionOut(inv.get("out"), result,
                                     inv.has("leader-rig") ? &as_leader : nullptr);
             !s.ok()) {
    return FailFile(inv, s);
  }
  if (inv.json) {
    Json j = Json::Object();
    j.set("model", m->name());
    j.set("version", g->model_version);
    j.set("frames", static_cast<int64_t>(result.leader.rows()));
    j.set("model_frames", static_cast<int64_t>(at_native.rows()));
    j.set("fps", in_fps);
    j.set("server_seconds", g->server_seconds);
    j.set("out", inv.get("out"));
    if (start) j.set("follower_start", StartJson(*start, start_how));
    *inv.out << j.Dump() << "\n";
  } else {
    *inv.out << absl::StrFormat(
        "model %s/%s: %d frames at %g fps (%d model frames at %g fps) in %.3f s server time; "
        "wrote %s\n",
        m->name(), g->model_version, result.leader.rows(), in_fps, at_native.rows(), native,
        g->server_seconds, inv.get("out"));
    if (start) *inv.out << StartLine(*start, start_how);
  }
  return kExitOk;
}

int Stream(Invocation& inv) {
  for (const char* f : {"model", "in"}) {
    if (inv.get(f).empty()) return Usage(inv, absl::StrCat("stream needs --", f));
  }
  if (inv.has("out")) {
    if (auto f = MotionFormatForPath(inv.get("out"));
        !IsPictureOut(inv.get("out")) && !IsGlbPath(inv.get("out")) && !f.ok()) {
      return Usage(inv, "--out must end in .txt, .csv, .json, .bvh, .glb, .png, .gif or .html");
    }
  }
  int code = 0;
  StreamOptions o;
  if (!ParseResample(inv, pb::RESAMPLE_DEFAULT, &o.resample, &code)) return code;
  if (!ParseRig(inv, &o.rig, &code)) return code;
  if (inv.has("deadline") && !ParseSeconds(inv.get("deadline"), &o.deadline)) {
    return Usage(inv, "--deadline must be a duration (seconds or e.g. 2m)");
  }
  if (!absl::SimpleAtoi(inv.get("resume-every", "90"), &o.resume_every) || o.resume_every < 0 ||
      o.resume_every > 100000) {
    return Usage(inv, "--resume-every must be an integer in [0, 100000]");
  }
  double fps = 0;
  if (inv.has("fps") &&
      (!absl::SimpleAtod(inv.get("fps"), &fps) || !(fps >= 0.1 && fps <= 10000))) {
    return Usage(inv, "--fps must be a number in [0.1, 10000]");
  }
  MotionClip clip;
  if (!ReadInput(inv, inv.get("in"), &clip, &code)) return code;
  auto m = inv.client->Describe(inv.get("model"), inv.get("version"));
  if (!m.ok()) return Fail(inv, m.status());
  if (!LabelFor(inv, *m, &o.label, &code)) return code;
  auto leader = MatchJoints(clip.leader, clip.joint_names, Names(m->skeleton().joint_names()),
                            inv.get("in"), inv.map());
  if (!leader.ok()) return FailFile(inv, leader.status());
  const double in_fps = clip.fps > 0 ? clip.fps : (m->native_fps() > 0 ? m->native_fps() : 15);
  o.fps = fps > 0 ? fps : in_fps;
  if (!ResampledFits(inv, leader->rows(), in_fps, o.fps, &code)) return code;
  const Frames frames = ResampleFrames(*leader, in_fps, o.fps);
  o.model = m->name();
  o.version = inv.get("version");
  o.realtime = inv.has("realtime");
  o.client_id = "mixmatch-cli";
  std::string start_how;
  if (!FollowerStartFor(inv, *m, clip, inv.get("in"), *leader, &o.follower_start, &start_how,
                        &code)) {
    return code;
  }
  auto result = inv.client->Stream(o, ToPoseFrames(frames));
  if (!result.ok()) return Fail(inv, result.status());
  // The follower aligned with the leader frames by seq; an unanswered frame holds the last pose.
  const Eigen::Index T = frames.rows();
  Frames follower = Frames::Zero(T, frames.cols());
  std::vector<bool> answered(T, false);
  for (const pb::FollowerFrame& f : result->frames) {
    if (f.seq() < static_cast<uint64_t>(T) && f.pose().positions_size() == frames.cols()) {
      std::copy(f.pose().positions().begin(), f.pose().positions().end(),
                follower.row(static_cast<Eigen::Index>(f.seq())).data());
      answered[f.seq()] = true;
    }
  }
  int64_t missing = 0;
  for (Eigen::Index t = 0; t < T; ++t) {
    if (answered[t]) continue;
    ++missing;
    if (t > 0) follower.row(t) = follower.row(t - 1);
  }
  MotionClip streamed;  // what --out writes
  streamed.joint_names = Names(m->skeleton().joint_names());
  streamed.parents.assign(m->skeleton().parents().begin(), m->skeleton().parents().end());
  streamed.fps = o.fps;
  streamed.leader = frames;
  streamed.follower = follower;
  if (inv.has("out") && !IsPictureOut(inv.get("out"))) {
    if (auto s = WriteMotionOut(inv.get("out"), streamed); !s.ok()) return FailFile(inv, s);
  }
  const LatencySummary e2e = Summarize(result->end_to_end_seconds);
  const LatencySummary srv = Summarize(result->server_seconds);
  const int64_t unanswered = std::max<int64_t>(0, missing - static_cast<int64_t>(result->dropped));
  // Smoothness at the stream's rate: the largest joint jump and bone change per frame of the
  // follower, beside the real motion of the file resampled the same way (its follower when the
  // file has one, else the leader).
  std::vector<std::pair<int, int>> bones;
  for (int j = 0; j < m->skeleton().parents_size(); ++j) {
    if (m->skeleton().parents(j) >= 0) bones.emplace_back(j, m->skeleton().parents(j));
  }
  Frames real = frames;
  bool have_real = false;
  if (clip.has_follower()) {
    auto rf = MatchJoints(clip.follower, clip.joint_names, Names(m->skeleton().joint_names()),
                          inv.get("in"), inv.map());
    if (rf.ok()) real = ResampleFrames(*rf, in_fps, o.fps), have_real = real.rows() == T;
  }
  if (inv.has("out") && IsPictureOut(inv.get("out"))) {
    if (auto s = WriteMotionPicture(inv.get("out"), streamed, have_real ? &real : nullptr,
                                    inv.has("label") ? inv.get("label") : inv.get("label-vector"));
        !s.ok()) {
      return FailPicture(inv, s);
    }
  }
  const eval::Spread jump = eval::Summarize(eval::MaxJointSteps(follower));
  const eval::Spread bone = eval::Summarize(eval::BoneChanges(follower, bones));
  const eval::Spread real_jump = eval::Summarize(eval::MaxJointSteps(real));
  const eval::Spread real_bone = eval::Summarize(eval::BoneChanges(real, bones));
  // The joint jump into the first new answer after each resume (steps[t - 1] is t-1 -> t).
  const std::vector<double> steps = eval::MaxJointSteps(follower);
  double seam_jump = 0, seam_excess = 0;  // and beyond the larger of its neighbouring steps
  for (uint64_t seq : result->seams) {
    if (seq < 1 || seq > steps.size()) continue;
    seam_jump = std::max(seam_jump, steps[seq - 1]);
    const double before = seq >= 2 ? steps[seq - 2] : 0,
                 after = seq < steps.size() ? steps[seq] : 0;
    seam_excess = std::max(seam_excess, steps[seq - 1] - std::max(before, after));
  }
  if (inv.json) {
    Json j = Json::Object();
    j.set("model", result->started.model_name());
    j.set("version", result->started.model_version());
    j.set("fps", o.fps);
    j.set("realtime", o.realtime);
    j.set("frames_sent", result->sent);
    j.set("frames_received", static_cast<int64_t>(result->frames.size()));
    j.set("frames_dropped", static_cast<int64_t>(result->dropped));
    j.set("frames_unanswered", unanswered);
    Json rj = Json::Object();
    rj.set("resumes", result->resumes);
    rj.set("frames_resent", result->resent);
    rj.set("token_bytes", static_cast<int64_t>(result->token_bytes));
    rj.set("longest_gap_ms", 1e3 * result->longest_gap_seconds);
    rj.set("seam_joint_jump_max_m", seam_jump);
    rj.set("seam_excess_max_m", seam_excess);
    j.set("resume", std::move(rj));
    j.set("latency_ms", LatencyJson(e2e));
    j.set("server_latency_ms", LatencyJson(srv));
    Json sm = Json::Object();
    sm.set("joint_jump_p99_m", jump.p99);
    sm.set("joint_jump_max_m", jump.max);
    sm.set("bone_change_p99_m", bone.p99);
    sm.set("bone_change_max_m", bone.max);
    sm.set("real_joint_jump_p99_m", real_jump.p99);
    sm.set("real_joint_jump_max_m", real_jump.max);
    sm.set("real_bone_change_p99_m", real_bone.p99);
    sm.set("real_bone_change_max_m", real_bone.max);
    j.set("smoothness", std::move(sm));
    if (inv.has("out")) j.set("out", inv.get("out"));
    if (o.follower_start) j.set("follower_start", StartJson(*o.follower_start, start_how));
    *inv.out << j.Dump() << "\n";
  } else {
    std::ostream& out = *inv.out;
    out << absl::StrFormat(
        "model %s/%s (native %g fps, lookahead %d); streamed %d frames at %g fps%s\n",
        result->started.model_name(), result->started.model_version(), result->started.native_fps(),
        result->started.lookahead(), result->sent, o.fps, o.realtime ? " (real time)" : "");
    if (o.follower_start) out << StartLine(*o.follower_start, start_how);
    out << absl::StrFormat("received %d follower frames, dropped %d, unanswered %d%s\n",
                           result->frames.size(), result->dropped, unanswered,
                           inv.has("out") ? "; wrote " + inv.get("out") : "");
    out << "latency end-to-end: " << FormatLatency(e2e) << "\n";
    out << "latency in server:  " << FormatLatency(srv) << "\n";
    if (result->resumes > 0) {
      out << absl::StrFormat(
          "resumed %d times (%d frames sent again); longest gap between answers %.1f ms; joint "
          "step at the seams up to %.2f cm (beyond both neighbouring steps: %.2f cm)\n",
          result->resumes, result->resent, 1e3 * result->longest_gap_seconds, 100 * seam_jump,
          100 * seam_excess);
    }
    out << absl::StrFormat(
        "smoothness per frame (p99 / max): joint jump %.1f / %.1f cm, bone change %.2f / %.2f cm; "
        "real motion resampled alike: %.1f / %.1f cm, %.2f / %.2f cm\n",
        100 * jump.p99, 100 * jump.max, 100 * bone.p99, 100 * bone.max, 100 * real_jump.p99,
        100 * real_jump.max, 100 * real_bone.p99, 100 * real_bone.max);
  }
  return missing > 0 ? kExitQuality : kExitOk;
}

int Bench(Invocation& inv) {
  BenchOptions o;
  o.target = inv.target;
  o.connect = inv.connect;
  int code = 0;
  if (!ParseResample(inv, pb::RESAMPLE_DEFAULT, &o.resample, &code)) return code;
  if (!absl::SimpleAtoi(inv.get("streams", "1"), &o.streams) || o.streams < 1 ||
      o.streams > 100000) {
    return Usage(inv, "--streams must be a positive integer");
  }
  if (!absl::SimpleAtod(inv.get("fps", "90"), &o.fps) || !(o.fps >= 0.1 && o.fps <= 10000)) {
    return Usage(inv, "--fps must be a number in [0.1, 10000]");
  }
  if (!absl::SimpleAtoi(inv.get("resume-every", "0"), &o.resume_every) || o.resume_every < 0 ||
      o.resume_every > 100000) {
    return Usage(inv, "--resume-every must be an integer in [0, 100000]");
  }
  if (!ParseSeconds(inv.get("duration", "10"), &o.duration) || o.duration <= absl::ZeroDuration()) {
    return Usage(inv, "--duration must be a positive duration (seconds or e.g. 1m)");
  }
  if (!ParseSeconds(inv.get("warmup", "1"), &o.warmup)) {
    return Usage(inv, "--warmup must be a duration");
  }
  o.trace_path = inv.get("trace", "");
  if (!ParseSeconds(inv.get("stagger", "1"), &o.stagger) || o.stagger < absl::ZeroDuration()) {
    return Usage(inv, "--stagger must be a duration >= 0 (seconds or e.g. 500ms)");
  }
  if (!ParseSeconds(inv.get("pace-tick", "0"), &o.pace_tick) ||
      o.pace_tick < absl::ZeroDuration() || o.pace_tick > absl::Seconds(1)) {
    return Usage(inv, "--pace-tick must be a duration in [0, 1s] (seconds or e.g. 500us)");
  }
  if (!absl::SimpleAtoi(inv.get("threads", "2"), &o.threads) || o.threads < 1 || o.threads > 64) {
    return Usage(inv, "--threads must be an integer in [1, 64]");
  }
  if (inv.has("connections") &&
      (!absl::SimpleAtoi(inv.get("connections"), &o.connections) || o.connections < 1)) {
    return Usage(inv, "--connections must be a positive integer");
  }
  const std::string engine = inv.get("engine", "grpc");
  if (engine == "grpc") {
    o.engine = BenchEngine::kGrpc;
  } else if (engine == "http2") {
    o.engine = BenchEngine::kHttp2;
    if (!inv.connect.tls_ca_file.empty()) {
      return Usage(inv, "--engine http2 speaks plaintext only (no --tls-ca)");
    }
    if (!inv.connect.lb_policy.empty()) {
      return Usage(inv, "--engine http2 connects to one address (no --lb)");
    }
  } else {
    return Usage(inv, "--engine must be grpc or http2");
  }
  MotionClip clip;
  if (inv.has("in") && !ReadInput(inv, inv.get("in"), &clip, &code)) return code;
  // The model: --model, else the first streamable one.
  pb::ModelDescription model;
  if (inv.has("model")) {
    auto m = inv.client->Describe(inv.get("model"), inv.get("version"));
    if (!m.ok()) return Fail(inv, m.status());
    model = *std::move(m);
  } else {
    auto list = inv.client->ListModels();
    if (!list.ok()) return Fail(inv, list.status());
    bool found = false;
    for (const pb::ModelDescription& m : list->models()) {
      if (m.streamable() && m.is_default()) {
        model = m;
        found = true;
        break;
      }
    }
    if (!found)
      return Fail(inv, absl::FailedPreconditionError("the server has no streamable model"));
  }
  o.model = model.name();
  o.version = inv.get("version");
  if (inv.has("label") || inv.has("label-vector")) {
    if (!LabelFor(inv, model, &o.label, &code)) return code;
  } else {
    for (int k = 0; k < model.class_names_size(); ++k) o.label.add_values(k == 0 ? 1.f : 0.f);
  }
  const std::vector<std::string> joints = Names(model.skeleton().joint_names());
  if (inv.has("in")) {
    auto leader = MatchJoints(clip.leader, clip.joint_names, joints, inv.get("in"), inv.map());
    if (!leader.ok()) return FailFile(inv, leader.status());
    const double in_fps = clip.fps > 0 ? clip.fps : model.native_fps();
    if (!ResampledFits(inv, leader->rows(), in_fps, o.fps, &code)) return code;
    o.leader = ResampleFrames(*leader, in_fps, o.fps);
  } else {
    // A synthetic SBU interaction (the leader steps forward and reaches), looped.
    if (static_cast<int>(joints.size()) != Skeleton::Sbu15().num_joints()) {
      return Usage(inv, "bench needs --in FILE for a model whose skeleton is not SBU's 15 joints");
    }
    SyntheticOptions so;
    so.sequences_per_class = 1;
    so.num_classes = 1;
    so.min_frames = so.max_frames = 30;
    const MotionSequence seq = GenerateSyntheticInteractions(so)[0];
    o.leader = ResampleFrames(seq.leader_frames(), seq.fps, o.fps);
    clip.joint_names = joints;
    clip.leader = seq.leader_frames();
    clip.follower = seq.follower_frames();
  }
  std::string start_how;
  if (!FollowerStartFor(inv, model, clip, inv.get("in"), o.leader, &o.follower_start, &start_how,
                        &code)) {
    return code;
  }
  if (!inv.json) {
    *inv.err << absl::StrFormat("bench: %d streams of %s at %g fps for %s (+%s warm-up)...\n",
                                o.streams, o.model, o.fps, absl::FormatDuration(o.duration),
                                absl::FormatDuration(o.warmup));
  }
  if (!o.trace_path.empty()) {  // an unwritable trace file is a file error, before the run
    if (auto s = WriteFileAtomic(o.trace_path, ""); !s.ok()) return FailFile(inv, s);
  }
  auto r = RunBench(o);
  if (!r.ok()) return Fail(inv, r.status());
  if (inv.json) {
    Json j = BenchResultToJson(*r);
    j.set("model", o.model);
    *inv.out << j.Dump() << "\n";
  } else {
    *inv.out << FormatBenchResult(*r);
  }
  return r->dropped + r->unanswered > 0 || r->streams_failed > 0 ? kExitQuality : kExitOk;
}

}  // namespace

bool FollowerStartFor(const Invocation& inv, const pb::ModelDescription& model,
                      const MotionClip& clip, const std::string& path, const Frames& leader,
                      std::optional<pb::Point>* out, std::string* how, int* code) {
  out->reset();
  how->clear();
  if (!model.needs_follower_start()) return true;
  std::vector<float> xyz;
  if (inv.has("follower-start")) {
    for (absl::string_view part : absl::StrSplit(inv.get("follower-start"), ',')) {
      float v = 0;
      if (!absl::SimpleAtof(absl::StripAsciiWhitespace(part), &v) || !std::isfinite(v)) {
        *code = Usage(inv, absl::StrCat("--follower-start: \"", part, "\" is not a number"));
        return false;
      }
      xyz.push_back(v);
    }
    if (xyz.size() != 3) {
      *code = Usage(inv, "--follower-start needs three numbers X,Y,Z (metres)");
      return false;
    }
    *how = "--follower-start";
  }
  // The root and facing as the server's normaliser reads them (a model it serves has a spec).
  auto sk =
      Skeleton::Create(model.skeleton().name(), Names(model.skeleton().joint_names()),
                       {model.skeleton().parents().begin(), model.skeleton().parents().end()}, {});
  auto spec = sk.ok() ? SpecForSkeleton(*sk, Heading::kRobust) : sk.status();
  if (xyz.empty() && clip.has_follower() && spec.ok()) {
    auto f = MatchJoints(clip.follower, clip.joint_names, Names(model.skeleton().joint_names()),
                         path, inv.map());
    if (f.ok() && f->rows() > 0) {
      const int root = spec->root_joint;
      xyz = {(*f)(0, 3 * root), (*f)(0, 3 * root + 1), (*f)(0, 3 * root + 2)};
      *how = "the input's follower";
    }
  }
  if (xyz.empty() && leader.rows() > 0 && spec.ok()) {
    xyz.resize(3);
    PointInFront(*spec, leader.row(0).data(), 1.0, xyz.data());
    *how = "1 m in front of the leader";
  }
  if (xyz.empty()) {
    *code = Usage(inv, absl::StrCat("model ", model.name(), "/", model.version(),
                                    " faces the follower: give --follower-start X,Y,Z (metres, "
                                    "where the follower's root stands at the first frame)"));
    return false;
  }
  pb::Point p;
  p.set_x(xyz[0]);
  p.set_y(xyz[1]);
  p.set_z(xyz[2]);
  *out = p;
  return true;
}

int ExitCodeFor(const absl::Status& s) {
  switch (s.code()) {
    case absl::StatusCode::kOk:
      return kExitOk;
    case absl::StatusCode::kUnavailable:
    case absl::StatusCode::kDeadlineExceeded:
      return kExitUnavailable;
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kNotFound:
    case absl::StatusCode::kFailedPrecondition:
    case absl::StatusCode::kResourceExhausted:
    case absl::StatusCode::kAlreadyExists:
    case absl::StatusCode::kOutOfRange:
    case absl::StatusCode::kUnimplemented:
      return kExitRejected;
    case absl::StatusCode::kUnauthenticated:
    case absl::StatusCode::kPermissionDenied:
      return kExitAuth;
    default:
      return kExitFailure;
  }
}

int Fail(const Invocation& inv, const absl::Status& s) {
  *inv.err << "error: " << absl::StatusCodeToString(s.code()) << ": " << s.message() << "\n";
  return ExitCodeFor(s);
}

int Usage(const Invocation& inv, const std::string& message) {
  *inv.err << "error: " << message << "\n(mixmatch --help for usage)\n";
  return kExitUsage;
}

bool ParseSeconds(const std::string& text, absl::Duration* out) {
  double s;
  if (absl::SimpleAtod(text, &s)) {
    if (!(s >= 0) || !std::isfinite(s)) return false;
    *out = absl::Seconds(s);
    return true;
  }
  absl::Duration d;
  if (!absl::ParseDuration(text, &d) || d < absl::ZeroDuration()) return false;
  *out = d;
  return true;
}

std::string ProgressBar(int64_t done, int64_t total, const std::string& note) {
  constexpr int kWidth = 30;
  const double f = total > 0 ? std::clamp(static_cast<double>(done) / total, 0.0, 1.0) : 0.0;
  const int filled = static_cast<int>(f * kWidth);
  std::string line = absl::StrFormat("[%s%s] %d/%d %3d%%  %s", std::string(filled, '#'),
                                     std::string(kWidth - filled, '.'), done, total,
                                     static_cast<int>(f * 100), note);
  // Redrawn in place with "\r": pad so a shorter line covers the previous one.
  if (line.size() < 78) line.resize(78, ' ');
  return line;
}

int FailFile(const Invocation& inv, const absl::Status& s) {
  *inv.err << "error: " << s.message() << "\n";
  return kExitFile;
}

int FailPicture(const Invocation& inv, const absl::Status& s) {
  if (s.code() != absl::StatusCode::kFailedPrecondition) return FailFile(inv, s);
  *inv.err << "error: " << s.message() << "\n";
  return kExitFailure;
}

bool ResampledFits(const Invocation& inv, int64_t rows, double from_fps, double to_fps, int* code) {
  const double out = rows <= 1 ? 1 : (rows - 1) * (to_fps / from_fps) + 1;
  if (out <= kMaxResampledFrames) return true;
  *code = FailFile(inv, absl::InvalidArgumentError(absl::StrFormat(
                            "%s: %d frames at %g fps would be %.0f frames at %g fps (the limit "
                            "is %d)",
                            inv.get("in"), rows, from_fps, out, to_fps, kMaxResampledFrames)));
  return false;
}

bool ReadInput(const Invocation& inv, const std::string& path, MotionClip* clip, int* code) {
  MotionReadOptions ro;
  if (inv.has("bvh-scale") &&
      (!absl::SimpleAtod(inv.get("bvh-scale"), &ro.bvh_scale) || !(ro.bvh_scale > 0))) {
    *code = Usage(inv, "--bvh-scale must be a positive number");
    return false;
  }
  const std::string who = absl::AsciiStrToLower(inv.get("sbu-leader", "auto"));
  if (who == "a") {
    ro.sbu_leader = 0;
  } else if (who == "b") {
    ro.sbu_leader = 1;
  } else if (who != "auto") {
    *code = Usage(inv, "--sbu-leader must be A, B or auto");
    return false;
  }
  absl::StatusOr<MotionClip> c;
  if (IsScenePath(path)) {  // glTF, FBX, COLLADA through assimp: the leader
    auto s = ReadSceneMotion(path, inv.has("bvh-scale") ? ro.bvh_scale : 0);
    if (!s.ok()) {
      *code = FailFile(inv, s.status());
      return false;
    }
    MotionClip clip;
    clip.joint_names = std::move(s->joint_names);
    clip.parents = std::move(s->parents);
    clip.fps = s->fps;
    clip.leader = std::move(s->positions);
    c = std::move(clip);
  } else {
    c = ReadMotionFile(path, ro);
  }
  if (!c.ok()) {
    *code = FailFile(inv, c.status());
    return false;
  }
  // A BVH file's numbers have no unit: without --bvh-scale, a rig whose unit is known (CMU's
  // 0.0564 m) gives it.
  if (!inv.has("bvh-scale") &&
      MotionFormatForPath(path).value_or(MotionFormat::kJson) == MotionFormat::kBvh) {
    const JointMap* rig = inv.map() != nullptr ? inv.map() : DetectJointMap(c->joint_names);
    if (rig != nullptr && rig->metres_per_unit > 0) {
      c->leader *= static_cast<float>(rig->metres_per_unit);
      if (c->has_follower()) c->follower *= static_cast<float>(rig->metres_per_unit);
      *inv.err << absl::StrFormat("note: %s: the %s rig, %g m per unit (--bvh-scale overrides)\n",
                                  path, rig->name, rig->metres_per_unit);
    }
  }
  if (inv.has("in-fps")) {
    if (!absl::SimpleAtod(inv.get("in-fps"), &c->fps) || !(c->fps >= 0.1 && c->fps <= 10000)) {
      *code = Usage(inv, "--in-fps must be a number in [0.1, 10000]");
      return false;
    }
  }
  *clip = *std::move(c);
  return true;
}

}  // namespace cli

int RunCli(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  using namespace cli;  // NOLINT: the exit codes and helpers
  Invocation inv;
  inv.out = &out;
  inv.err = &err;
  // The grammar all mixmatch programs share (model/util/command_line.h); which flags a command
  // takes is checked below, once the command is known.
  FlagSpec spec;
  spec.switches = Switches();
  spec.any_value = true;
  auto parsed = ParsedArgs::Parse(args, spec);
  if (!parsed.ok()) return Usage(inv, std::string(parsed.status().message()));
  inv.flags = parsed->values();
  const std::vector<std::string>& words = parsed->positional();
  if (inv.has("help")) {
    if (!words.empty() && words[0] == "augment") {
      out << kAugmentUsage;
    } else if (!words.empty() && words[0] == "render") {
      out << kRenderUsage;
    } else if (!words.empty() && words[0] == "convert") {
      out << kConvertUsage;
    } else {
      out << kUsage;
    }
    return kExitOk;
  }
  if (words.empty()) {
    err << kUsage;
    return kExitUsage;
  }
  inv.command = words[0];
  inv.words.assign(words.begin() + 1, words.end());
  const auto known = CommandFlags().find(inv.command);
  if (known == CommandFlags().end()) {
    return Usage(inv, "unknown command \"" + inv.command + "\"");
  }
  for (const auto& [name, value] : inv.flags) {
    if (GlobalFlags().count(name) == 0 && known->second.count(name) == 0) {
      return Usage(inv, "unknown flag --" + name + " for " + inv.command);
    }
  }
  if (inv.command != "model" && inv.command != "augment" && !inv.words.empty()) {
    return Usage(inv, "unexpected argument \"" + inv.words[0] + "\" for " + inv.command);
  }
  inv.json = inv.has("json");
  if (inv.has("joint-map")) {
    auto map = LoadJointMap(inv.get("joint-map"));
    if (!map.ok()) {
      return map.status().code() == absl::StatusCode::kNotFound
                 ? Usage(inv, std::string(map.status().message()))
                 : FailFile(inv, map.status());
    }
    inv.joint_map = *std::move(map);
  }
  if (!ParseSeconds(inv.get("timeout", "10"), &inv.connect.timeout) ||
      inv.connect.timeout <= absl::ZeroDuration()) {
    return Usage(inv, "--timeout must be a positive duration (seconds or e.g. 1m30s)");
  }
  if (!absl::SimpleAtoi(inv.get("retries", "5"), &inv.connect.retry.max_attempts) ||
      inv.connect.retry.max_attempts < 1) {
    return Usage(inv, "--retries must be a positive integer");
  }
  inv.connect.token = inv.get("token");
  inv.connect.tls_ca_file = inv.get("tls-ca");
  inv.connect.lb_policy = inv.get("lb");
  if (inv.connect.lb_policy == "pick_first") inv.connect.lb_policy.clear();
  if (!inv.connect.lb_policy.empty() && inv.connect.lb_policy != "round_robin") {
    return Usage(inv, "--lb must be round_robin or pick_first");
  }
  if (inv.command == "render") return RunRender(inv);  // local files only
  if (inv.command == "convert") return RunConvert(inv);
  inv.target = inv.get("server", "localhost:50051");
  if (inv.target.empty()) return Usage(inv, "--server must be HOST:PORT");
  auto client = Client::Connect(inv.target, inv.connect);
  if (!client.ok()) return FailFile(inv, client.status());
  inv.client = *std::move(client);

  if (inv.command == "health") return Health(inv);
  if (inv.command == "models") return Models(inv);
  if (inv.command == "model") return Model(inv);
  if (inv.command == "generate") return Generate(inv);
  if (inv.command == "stream") return Stream(inv);
  if (inv.command == "bench") return Bench(inv);
  return RunAugment(inv);
}

}  // namespace mixmatch::client
