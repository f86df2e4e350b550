#include "model/eval/pose_metrics.h"

#include <cmath>
#include <limits>

#include "model/data/sbu_reader.h"

namespace mixmatch::eval {

double SequenceAfd(const Frames& pred, const Frames& truth) {
  const int T = static_cast<int>(pred.rows());
  if (T == 0) return 0.0;
  double sum = 0;
  for (int t = 0; t < T; ++t) sum += (pred.row(t) - truth.row(t)).cast<double>().squaredNorm();
  return sum / T;
}

double SequenceMpjpe(const Frames& pred, const Frames& truth) {
  const int T = static_cast<int>(pred.rows());
  const int J = static_cast<int>(pred.cols() / 3);
  if (T == 0 || J == 0) return 0.0;
  double sum = 0;
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < J; ++j) {
      double d2 = 0;
      for (int a = 0; a < 3; ++a) {
        const double d = static_cast<double>(pred(t, 3 * j + a)) - truth(t, 3 * j + a);
        d2 += d * d;
      }
      sum += std::sqrt(d2);
    }
  }
  return sum / (static_cast<double>(T) * J);
}

Frames SbuNormalizedRawToMetres(const Frames& normalized_raw,
                                const std::vector<FrameTransform>& transforms) {
  Frames f = Denormalize(normalized_raw, transforms);
  SbuRawToMetres(&f);
  return f;
}

Frames MetricNormalizedToReferenceRaw(const Frames& normalized_metres,
                                      const std::vector<FrameTransform>& model_transforms,
                                      const std::vector<FrameTransform>& reference_transforms) {
  Frames f = Denormalize(normalized_metres, model_transforms);
  SbuMetresToRaw(&f);
  const int joints = static_cast<int>(f.cols() / 3);
  for (Eigen::Index t = 0; t < f.rows(); ++t) {
    NormalizeFrame(reference_transforms[t], f.row(t).data(), f.row(t).data(), joints);
  }
  return f;
}

Frames MetricToReferenceRawMaps(const std::vector<FrameTransform>& model_transforms,
                                const std::vector<FrameTransform>& reference_transforms) {
  const Eigen::Index T = static_cast<Eigen::Index>(model_transforms.size());
  // The map is affine per frame: one joint at the origin and at each unit vector, per frame.
  Frames probe = Frames::Zero(T, 12);
  for (Eigen::Index t = 0; t < T; ++t) {
    for (int k = 0; k < 3; ++k) probe(t, 3 * (k + 1) + k) = 1;
  }
  const Frames mapped =
      MetricNormalizedToReferenceRaw(probe, model_transforms, reference_transforms);
  Frames maps(T, 9);
  for (Eigen::Index t = 0; t < T; ++t) {
    for (int k = 0; k < 3; ++k) {    // column k: the image of unit vector k
      for (int i = 0; i < 3; ++i) {  // row i
        maps(t, 3 * i + k) = mapped(t, 3 * (k + 1) + i) - mapped(t, i);
      }
    }
  }
  return maps;
}

ClassMeans MeanByClass(absl::Span<const double> values, absl::Span<const int> class_of,
                       const std::vector<int>& class_ids) {
  const int n = static_cast<int>(class_ids.size());
  ClassMeans m;
  m.class_ids = class_ids;
  m.mean.assign(n, 0.0);
  m.count.assign(n, 0);
  double total = 0;
  int total_count = 0;
  for (size_t i = 0; i < values.size(); ++i) {
    for (int k = 0; k < n; ++k) {
      if (class_ids[k] != class_of[i]) continue;
      m.mean[k] += values[i];
      m.count[k] += 1;
      total += values[i];
      ++total_count;
      break;
    }
  }
  double classes = 0;
  int with_data = 0;
  for (int k = 0; k < n; ++k) {
    if (m.count[k] == 0) {
      m.mean[k] = std::numeric_limits<double>::quiet_NaN();
      continue;
    }
    m.mean[k] /= m.count[k];
    classes += m.mean[k];
    ++with_data;
  }
  m.mean_all = total_count > 0 ? total / total_count : 0.0;
  m.mean_of_classes = with_data > 0 ? classes / with_data : 0.0;
  return m;
}

PoseErrors ComputePoseErrors(const std::vector<Frames>& pred, const std::vector<Frames>& truth,
                             const std::vector<Frames>& pred_m,
                             const std::vector<Frames>& truth_m) {
  PoseErrors e;
  for (size_t i = 0; i < pred.size(); ++i) e.afd.push_back(SequenceAfd(pred[i], truth[i]));
  for (size_t i = 0; i < pred_m.size(); ++i) {
    e.afd_m.push_back(SequenceAfd(pred_m[i], truth_m[i]));
    e.mpjpe_mm.push_back(1000.0 * SequenceMpjpe(pred_m[i], truth_m[i]));
  }
  return e;
}

}  // namespace mixmatch::eval
