#include "server/coordinates.h"

#include <cmath>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace mixmatch::server {
namespace {

// The SBU map of model/data/sbu_reader.h, per coordinate, in metres:
//   X_m = (1280 - 2560 x) / 1000,  Y_m = (960 - 1920 y) / 1000,  Z_m = z * 10 / 7.8125.
// Kept here as the same per-axis affine formulas on single frames (SbuMetresToRaw works on
// whole Frames); tested against SbuMetresToRaw.
constexpr double kA[3] = {-2.56, -1.92, 10.0 / 7.8125};  // metres per raw unit
constexpr double kB[3] = {1.28, 0.96, 0.0};              // metres at raw 0

}  // namespace

CoordinateMap::CoordinateMap(const ClientConvention& client, Units model_units, int joints)
    : client_(client), model_units_(model_units), joints_(joints) {}

void CoordinateMap::ToModel(const float* in, float* out) const {
  const double s = client_.metres_per_unit;
  for (int j = 0; j < joints_; ++j) {
    double x = in[3 * j] * s, y = in[3 * j + 1] * s, z = in[3 * j + 2] * s;
    if (client_.z_up) {
      const double up = z;
      z = -y;
      y = up;
    }
    double m[3] = {x, y, z};
    for (int a = 0; a < 3; ++a) {
      out[3 * j + a] =
          static_cast<float>(model_units_ == Units::kSbuRaw ? (m[a] - kB[a]) / kA[a] : m[a]);
    }
  }
}

void CoordinateMap::ToClient(const float* in, float* out) const {
  const double s = client_.metres_per_unit;
  for (int j = 0; j < joints_; ++j) {
    double m[3];
    for (int a = 0; a < 3; ++a) {
      m[a] = model_units_ == Units::kSbuRaw ? kA[a] * in[3 * j + a] + kB[a] : in[3 * j + a];
    }
    double x = m[0], y = m[1], z = m[2];
    if (client_.z_up) {
      const double up = y;
      y = -z;
      z = up;
    }
    out[3 * j] = static_cast<float>(x / s);
    out[3 * j + 1] = static_cast<float>(y / s);
    out[3 * j + 2] = static_cast<float>(z / s);
  }
}

absl::Status ValidateFollowerStart(absl::Span<const float> start, bool needed, float max_abs,
                                   absl::string_view model, absl::string_view field) {
  if (!needed) return absl::OkStatus();
  if (start.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": required by model ", model,
                                                   " (heading axis: it faces the follower)"));
  }
  return ValidatePose(start, 1, max_abs, field);
}

absl::Status CheckFollowerStart(const float* start, const float* leader, int root,
                                absl::string_view field) {
  const double d = std::hypot(static_cast<double>(start[0]) - leader[3 * root],
                              static_cast<double>(start[2]) - leader[3 * root + 2]);
  if (d >= kMinFollowerDistance) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat(field, ": ", absl::SixDigits(d),
                                                 " m from the leader's root at the first frame, "
                                                 "horizontally; the follower must stand at least ",
                                                 kMinFollowerDistance, " m away"));
}

absl::Status ValidatePose(absl::Span<const float> pose, int joints, float max_abs,
                          absl::string_view field) {
  if (static_cast<int>(pose.size()) != 3 * joints) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": expected ", 3 * joints, " values (",
                                                   joints, " joints x 3), got ", pose.size()));
  }
  for (size_t i = 0; i < pose.size(); ++i) {
    if (!std::isfinite(pose[i])) {
      return absl::InvalidArgumentError(absl::StrCat(field, "[", i, "] is not finite"));
    }
    if (std::fabs(pose[i]) > max_abs) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, "[", i, "] = ", pose[i], " exceeds the limit ", max_abs));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<nn::Mat> ResolveLabel(absl::Span<const float> values,
                                     absl::Span<const std::string> class_names,
                                     const std::vector<std::string>& model_classes,
                                     absl::string_view field) {
  const int n = static_cast<int>(model_classes.size());
  if (values.empty() == class_names.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": set exactly one of values or class_names"));
  }
  nn::Mat label = nn::Mat::Zero(1, n);
  if (!values.empty()) {
    if (static_cast<int>(values.size()) != n) {
      return absl::InvalidArgumentError(absl::StrCat(field, ".values: the model has ", n,
                                                     " classes, got ", values.size(), " values"));
    }
    for (int k = 0; k < n; ++k) {
      if (!std::isfinite(values[k]) || std::fabs(values[k]) > 100) {
        return absl::InvalidArgumentError(
            absl::StrCat(field, ".values[", k, "] must be finite and within [-100, 100]"));
      }
      label(0, k) = values[k];
    }
    return label;
  }
  for (size_t i = 0; i < class_names.size(); ++i) {
    std::string entry = class_names[i];
    float w = 1;
    if (const size_t eq = entry.find('='); eq != std::string::npos) {
      if (!absl::SimpleAtof(entry.substr(eq + 1), &w) || !std::isfinite(w) || std::fabs(w) > 100) {
        return absl::InvalidArgumentError(
            absl::StrCat(field, ".class_names[", i, "]: bad weight in \"", entry, "\""));
      }
      entry = entry.substr(0, eq);
    }
    int k = -1;
    for (int c = 0; c < n; ++c) {
      if (absl::EqualsIgnoreCase(model_classes[c], entry)) k = c;
    }
    if (k < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".class_names[", i, "]: unknown class \"", entry,
                       "\" (known: ", absl::StrJoin(model_classes, ", "), ")"));
    }
    label(0, k) = w;
  }
  return label;
}

}  // namespace mixmatch::server
