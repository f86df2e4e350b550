// The API's coordinate convention (mixmatch.v1.Convention: length unit and up axis) as the
// server's ClientConvention; shared by the streaming sessions, Generate and augmentation jobs.
#ifndef MIXMATCH_SERVER_CONVENTION_PROTO_H_
#define MIXMATCH_SERVER_CONVENTION_PROTO_H_

#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "mixmatch/v1/reaction.pb.h"
#include "server/coordinates.h"

namespace mixmatch::server {

// InvalidArgument naming `field` (e.g. "config.convention") for an unknown unit or axis.
absl::StatusOr<ClientConvention> ConventionFromProto(const mixmatch::v1::Convention& c,
                                                     absl::string_view field);

// The follower's bone lengths in client units (J entries, 0 at roots) from a Rig, or empty
// when the rig is unset (the model's own bones). InvalidArgument naming `field`
// (".bone_lengths" / ".bone_lengths[j]") for a wrong count or a non-root length that is not
// finite or not in [1 mm, 10 m]. `parents`: the model skeleton's (J).
absl::StatusOr<std::vector<float>> RigFromProto(const mixmatch::v1::Rig& rig,
                                                const std::vector<int>& parents,
                                                const ClientConvention& convention,
                                                absl::string_view field);

// A follower start position as (x, y, z), client units; empty when unset. ValidateFollowerStart
// checks it.
std::vector<float> FollowerStartFromProto(bool has, const mixmatch::v1::Point& p);

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_CONVENTION_PROTO_H_
