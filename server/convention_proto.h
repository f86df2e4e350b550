// The API's coordinate convention (mixmatch.v1.Convention: length unit and up axis) as the
// server's ClientConvention; shared by the streaming sessions, Generate and augmentation jobs.
#ifndef MIXMATCH_SERVER_CONVENTION_PROTO_H_
#define MIXMATCH_SERVER_CONVENTION_PROTO_H_

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "mixmatch/v1/reaction.pb.h"
#include "server/coordinates.h"

namespace mixmatch::server {

// InvalidArgument naming `field` (e.g. "config.convention") for an unknown unit or axis.
absl::StatusOr<ClientConvention> ConventionFromProto(const mixmatch::v1::Convention& c,
                                                     absl::string_view field);

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_CONVENTION_PROTO_H_
