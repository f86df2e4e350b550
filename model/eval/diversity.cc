#include "model/eval/diversity.h"

#include <limits>

namespace mixmatch::eval {
namespace {

// Mean distance of `pairs` random pairs of distinct entries of rows (indices into features).
double MeanPairDistance(const nn::MatD& features, const std::vector<int>& rows, int pairs,
                        nn::Rng* rng) {
  const int n = static_cast<int>(rows.size());
  if (n < 2 || pairs <= 0) return std::numeric_limits<double>::quiet_NaN();
  double sum = 0;
  for (int p = 0; p < pairs; ++p) {
    const int a = static_cast<int>(rng->Next() % n);
    // b uniform over the other n - 1 entries.
    int b = static_cast<int>(rng->Next() % (n - 1));
    if (b >= a) ++b;
    sum += (features.row(rows[a]) - features.row(rows[b])).norm();
  }
  return sum / pairs;
}

}  // namespace

double Diversity(const nn::MatD& features, const DiversityOptions& options) {
  std::vector<int> rows(features.rows());
  for (int i = 0; i < static_cast<int>(rows.size()); ++i) rows[i] = i;
  nn::Rng rng(options.seed);
  const double d = MeanPairDistance(features, rows, options.diversity_pairs, &rng);
  return d == d ? d : 0.0;
}

Multimodality ComputeMultimodality(const nn::MatD& features, absl::Span<const int> class_of,
                                   const std::vector<int>& class_ids,
                                   const DiversityOptions& options) {
  Multimodality m;
  m.class_ids = class_ids;
  nn::Rng rng(options.seed);
  double sum = 0;
  int used = 0;
  for (int c : class_ids) {
    std::vector<int> rows;
    for (int i = 0; i < static_cast<int>(class_of.size()); ++i) {
      if (class_of[i] == c) rows.push_back(i);
    }
    const double d = MeanPairDistance(features, rows, options.multimodality_pairs, &rng);
    m.per_class.push_back(d);
    if (d == d) {
      sum += d;
      ++used;
    }
  }
  m.mean = used > 0 ? sum / used : 0.0;
  return m;
}

}  // namespace mixmatch::eval
