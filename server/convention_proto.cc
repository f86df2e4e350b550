#include "server/convention_proto.h"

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

}  // namespace mixmatch::server
