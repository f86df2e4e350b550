// Skeleton: joint names, parent links, bones and body-part slices.
//
// J = joints. Joint j's parent is parents()[j] (-1 for the root). A bone is the segment from a
// joint to its parent, so a skeleton with one root has J - 1 bones. A body-part slice is an
// ordered list of joint indices; the generator encodes each slice as one stream.
//
// Any skeleton can be described in a small text file (see ParseSkeletonText):
//
//   # comment
//   name sbu15
//   joint HEAD NECK          # joint NAME PARENT   ("-" for the root)
//   joint NECK TORSO
//   joint TORSO -
//   part trunk HEAD NECK TORSO   # part NAME JOINT...
//
// Joints may come in any order; exactly one has the parent "-". Every part names known joints.
#ifndef MIXMATCH_MODEL_DATA_SKELETON_H_
#define MIXMATCH_MODEL_DATA_SKELETON_H_

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace mixmatch {

struct BodyPart {
  std::string name;
  std::vector<int> joints;  // indices into Skeleton joints, in stream order
};

// Immutable after construction; safe to share between threads.
class Skeleton {
 public:
  // REQUIRES: names.size() == parents.size(); parents[j] in [-1, J), acyclic (parents may come
  // after their children, as in SBU's joint order); parts name valid joints. Returns
  // InvalidArgument otherwise.
  static absl::StatusOr<Skeleton> Create(std::string name, std::vector<std::string> joint_names,
                                         std::vector<int> parents, std::vector<BodyPart> parts);

  // The SBU Kinect 15-joint skeleton with the reference's five slices
  // (left arm, right arm, left leg, right leg, trunk).
  static const Skeleton& Sbu15();

  const std::string& name() const { return name_; }
  int num_joints() const { return static_cast<int>(joint_names_.size()); }
  const std::vector<std::string>& joint_names() const { return joint_names_; }
  const std::vector<int>& parents() const { return parents_; }
  // (child, parent) for every non-root joint, in joint order.
  const std::vector<std::pair<int, int>>& bones() const { return bones_; }
  const std::vector<BodyPart>& parts() const { return parts_; }
  // Index of the joint with this name, or -1.
  int JointIndex(absl::string_view name) const;

  // The text form accepted by ParseSkeletonText.
  std::string ToText() const;

 private:
  Skeleton() = default;
  std::string name_;
  std::vector<std::string> joint_names_;
  std::vector<int> parents_;
  std::vector<std::pair<int, int>> bones_;
  std::vector<BodyPart> parts_;
};

// Joint j's left/right counterpart by name (prefixes L_/R_, l_/r_, Left/Right, left/right:
// SBU's L_HIP and R_HIP, a BVH rig's LeftUpLeg and RightUpLeg), j itself when it has none.
std::vector<int> MirrorPartners(const Skeleton& skeleton);

// Parses the text format above. Errors name `source` (a file name) and the line.
absl::StatusOr<Skeleton> ParseSkeletonText(absl::string_view text, absl::string_view source);
// Reads and parses a skeleton file.
absl::StatusOr<Skeleton> ReadSkeletonFile(const std::string& path);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_SKELETON_H_
