#include "server/convention_proto.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace mixmatch::server {

namespace pb = ::mixmatch::v1;

absl::StatusOr<ClientConvention> ConventionFromProto(const pb::Convention& c,
                                                     absl::string_view field) {
  ClientConvention out;
  switch (c.units()) {
    case pb::LENGTH_UNIT_METRES:
      out.metres_per_unit = 1;
      break;
    case pb::LENGTH_UNIT_CENTIMETRES:
      out.metres_per_unit = 0.01;
      break;
    case pb::LENGTH_UNIT_MILLIMETRES:
      out.metres_per_unit = 0.001;
      break;
    default:
      return absl::InvalidArgumentError(absl::StrCat(field, ".units: unknown value ", c.units()));
  }
  switch (c.up()) {
    case pb::UP_AXIS_Y:
      out.z_up = false;
      break;
    case pb::UP_AXIS_Z:
      out.z_up = true;
      break;
    default:
      return absl::InvalidArgumentError(absl::StrCat(field, ".up: unknown value ", c.up()));
  }
  return out;
}

absl::StatusOr<std::vector<float>> RigFromProto(const pb::Rig& rig, const std::vector<int>& parents,
                                                const ClientConvention& convention,
                                                absl::string_view field) {
  const int J = static_cast<int>(parents.size());
  if (rig.bone_lengths_size() == 0) return std::vector<float>();
  if (rig.bone_lengths_size() != J) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".bone_lengths: the skeleton has ", J,
                                                   " joints, got ", rig.bone_lengths_size()));
  }
  std::vector<float> out(J, 0.0f);
  // 1 mm to 10 m in client units: no character has a bone outside that, and a bone far shorter
  // than its float coordinates' resolution has no direction (the GLB writer skips bones under
  // 1 um, so a rig of such bones could not be written).
  const double min_len = 1e-3 / convention.metres_per_unit,
               max_len = 10.0 / convention.metres_per_unit;
  for (int j = 0; j < J; ++j) {
    if (parents[j] < 0) continue;
    const float v = rig.bone_lengths(j);
    if (!std::isfinite(v) || !(v >= min_len) || v > max_len) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".bone_lengths[", j, "] = ", v, ": must be finite and in [", min_len,
                       ", ", max_len, "] (1 mm to 10 m in the request's unit)"));
    }
    out[j] = v;
  }
  return out;
}

std::vector<float> FollowerStartFromProto(bool has, const pb::Point& p) {
  if (!has) return {};
  return {p.x(), p.y(), p.z()};
}

}  // namespace mixmatch::server
