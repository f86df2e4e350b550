// Internals of the `mixmatch` command line shared by cli.cc and cli_augment.cc.
#ifndef MIXMATCH_CLIENT_CLI_INTERNAL_H_
#define MIXMATCH_CLIENT_CLI_INTERNAL_H_

#include <map>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "client/client.h"
#include "client/frames.h"
#include "model/data/motion_io.h"

namespace mixmatch::client::cli {

// Exit codes (documented in --help).
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;     // anything else (INTERNAL, UNKNOWN, ...)
inline constexpr int kExitUsage = 2;       // bad command line, unknown label name
inline constexpr int kExitNotServing = 3;  // health: not SERVING
inline constexpr int kExitFile = 4;  // an input file unreadable or malformed; output unwritable
inline constexpr int kExitUnavailable = 5;  // server unreachable, UNAVAILABLE or deadline exceeded
inline constexpr int kExitRejected = 6;  // the server rejected the request (INVALID_ARGUMENT, ...)
inline constexpr int kExitAuth = 7;      // UNAUTHENTICATED or PERMISSION_DENIED
inline constexpr int kExitJob = 8;       // augment: the job FAILED or was CANCELLED
inline constexpr int kExitQuality = 9;   // stream / bench: frames dropped or unanswered

// One parsed command line.
struct Invocation {
  std::string command;             // e.g. "generate", "augment"
  std::vector<std::string> words;  // positional words after the command
  std::map<std::string, std::string> flags;
  bool json = false;
  std::ostream* out = nullptr;
  std::ostream* err = nullptr;
  std::string target;
  ConnectOptions connect;
  std::unique_ptr<Client> client;
  std::optional<JointMap> joint_map;  // --joint-map NAME|FILE; empty: found per file

  const JointMap* map() const { return joint_map ? &*joint_map : nullptr; }

  bool has(const std::string& name) const { return flags.count(name) > 0; }
  std::string get(const std::string& name, const std::string& def = "") const {
    auto it = flags.find(name);
    return it == flags.end() ? def : it->second;
  }
};

// "error: CODE: message" on err; returns the exit code of the status' class.
int Fail(const Invocation& inv, const absl::Status& s);
// A usage error (exit 2) with the message and a pointer to --help.
int Usage(const Invocation& inv, const std::string& message);
int ExitCodeFor(const absl::Status& s);
// Seconds ("2.5") or an absl duration ("1m30s"); false when malformed or negative.
bool ParseSeconds(const std::string& text, absl::Duration* out);
// "[#########...........] 37/300  12%  running" (bar width 30), padded with spaces to 78
// characters so that redrawing it after "\r" covers a longer previous line.
std::string ProgressBar(int64_t done, int64_t total, const std::string& note);

// A file error keeps its message, classed as exit 4.
int FailFile(const Invocation& inv, const absl::Status& s);
// A picture that could not be written: FAILED_PRECONDITION (this build has no viewer script) is
// a local failure, exit 1; anything else a file error, exit 4.
int FailPicture(const Invocation& inv, const absl::Status& s);
// The most frames a leader may have after resampling to another rate.
inline constexpr int kMaxResampledFrames = 1000000;
// False (and the error written, *code set) when `rows` frames at from_fps resampled to to_fps
// would exceed kMaxResampledFrames.
bool ResampledFits(const Invocation& inv, int64_t rows, double from_fps, double to_fps, int* code);
// Reads a motion file with the input flags (--bvh-scale, --sbu-leader, --in-fps). On failure
// writes the error and sets *code.
bool ReadInput(const Invocation& inv, const std::string& path, MotionClip* clip, int* code);

// The follower's start position for a model that faces the follower
// (ModelDescription.needs_follower_start; left unset for the others): --follower-start X,Y,Z
// (metres, in the input's coordinates), else the root of the input file's own follower at the
// first frame, else 1 m in front of the leader's first frame (its hips and shoulders). `clip`
// was read from `path`; `leader`: its leader matched to the model's joints; *how says which, for
// the summary line. On a bad flag writes the error, sets *code and returns false.
bool FollowerStartFor(const Invocation& inv, const pb::ModelDescription& model,
                      const MotionClip& clip, const std::string& path, const Frames& leader,
                      std::optional<pb::Point>* out, std::string* how, int* code);

int RunAugment(Invocation& inv);
extern const char kAugmentUsage[];

// `render`: motion files to a picture (cli_render.cc); needs no server.
int RunRender(Invocation& inv);
extern const char kRenderUsage[];
// `convert`: a motion file to another format (cli_render.cc); needs no server.
int RunConvert(Invocation& inv);
extern const char kConvertUsage[];
// Writes `motion` (its leader and follower) to a .png, .gif or .html picture, with the real
// follower `real` (when non-null, the leader's shape) as a second panel, captioned with
// `label`. True for such a path; false (nothing written) for another extension.
bool IsPictureOut(const std::string& path);
// Writes `motion` by the path's extension: SBU text, CSV or JSON with both persons, or the
// follower as an animated skeleton (.bvh: model/data/bvh_writer.h; .glb: gltf_writer.h;
// metres, at the clip's fps).
bool IsGlbPath(const std::string& path);
// A skeleton file's names and unit other than the model's (--leader-rig).
struct SkeletonOut {
  std::vector<std::string> names;  // J joint names ("" keeps the model's)
  double units_per_metre = 1;      // BVH only; glTF is metres
};
absl::Status WriteMotionOut(const std::string& path, const MotionClip& motion,
                            const SkeletonOut* skeleton = nullptr);
// The leader's rig for --leader-rig: the rig's joint name of every model joint that one rig
// joint gives (others keep the model's name), and the leader file's unit (BVH).
SkeletonOut LeaderSkeleton(const Invocation& inv, const MotionClip& leader_file,
                           const std::vector<std::string>& model_joints);
absl::Status WriteMotionPicture(const std::string& path, const MotionClip& motion,
                                const Frames* real, const std::string& label);

}  // namespace mixmatch::client::cli

#endif  // MIXMATCH_CLIENT_CLI_INTERNAL_H_
