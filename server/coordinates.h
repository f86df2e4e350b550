// Coordinate maps between a client's world frame and a model's units, and input validation.
//
// Client frame: a length unit (metres, centimetres, millimetres) and an up axis (Y up, or Z up
// right-handed). Internally everything first goes to metres, Y up (Z up -> Y up: x' = x,
// y' = z, z' = -y), then to the model's units (SBU raw: the data set's per-axis affine map,
// see model/data/sbu_reader.h). Every map is affine per coordinate, so interpolation commutes
// with it, and ToClient inverts ToModel to float rounding.
#ifndef MIXMATCH_SERVER_COORDINATES_H_
#define MIXMATCH_SERVER_COORDINATES_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "model/data/motion.h"
#include "model/nn/tensor.h"

namespace mixmatch::server {

struct ClientConvention {
  double metres_per_unit = 1.0;  // default metres (0.01 for centimetres, 0.001 millimetres)
  bool z_up = false;             // default Y up
};

// Thread safety: const methods only after construction; share freely.
class CoordinateMap {
 public:
  CoordinateMap(const ClientConvention& client, Units model_units, int joints);
  int joints() const { return joints_; }
  // in, out: 3J floats (may alias).
  void ToModel(const float* in, float* out) const;
  void ToClient(const float* in, float* out) const;

 private:
  ClientConvention client_;
  Units model_units_;
  int joints_;
};

// The follower's start position (the models of heading axis face it): horizontally at least
// this far (metres) from the leader's root at the first frame, so that the direction to it is
// defined.
constexpr double kMinFollowerDistance = 0.1;

// For a model that faces the follower (`needed`; for other models nothing is checked): the
// follower's start position `start` (x, y, z, client units) is set and finite within
// `max_abs` (ValidatePose). InvalidArgument naming `field` otherwise ("required by model
// `model`" when it is empty).
absl::Status ValidateFollowerStart(absl::Span<const float> start, bool needed, float max_abs,
                                   absl::string_view model, absl::string_view field);

// InvalidArgument naming `field` when `start` (the follower's root, x, y, z) lies horizontally
// closer than kMinFollowerDistance to the root joint `root` of `leader` (3J); both in a metric
// model's units (metres, Y up).
absl::Status CheckFollowerStart(const float* start, const float* leader, int root,
                                absl::string_view field);

// InvalidArgument naming `field` when the pose does not have 3J values, holds a NaN or an
// infinity, or a value with |v| > max_abs (client units).
absl::Status ValidatePose(absl::Span<const float> pose, int joints, float max_abs,
                          absl::string_view field);

// A label from weights or class names ("name" = 1, "name=w" = w; case-insensitive). Exactly
// one of the two may be non-empty. InvalidArgument naming `field` (".values" /
// ".class_names") for a wrong length, a non-finite weight, an unknown name or both/neither.
absl::StatusOr<nn::Mat> ResolveLabel(absl::Span<const float> values,
                                     absl::Span<const std::string> class_names,
                                     const std::vector<std::string>& model_classes,
                                     absl::string_view field);

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_COORDINATES_H_
