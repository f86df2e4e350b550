// Diversity and multimodality of generated motion (the Action2Motion protocol, docs/reference.md).
//
// M = samples, F = feature dimensions; features (M, F), one row per generated sequence, from the
// recognition network's feature layer (recognizer.h).
//
//   Diversity     = (1 / S_d) sum_i |v_{a_i} - v_{b_i}|, S_d = 200 random pairs (a_i, b_i) of
//                   distinct samples of the whole set.
//   Multimodality = (1 / (C S_l)) sum_c sum_i |v_{c,a_i} - v_{c,b_i}|, S_l = 20 random pairs of
//                   distinct samples of each class c; classes with fewer than 2 samples are
//                   skipped (and left out of C).
// Pairs are drawn with replacement (a pair may repeat) from nn::Rng with a fixed seed, so the
// numbers are reproducible on every platform. The generator of this project is deterministic
// given a leader and a label, so "samples of a class" are the reactions to the different leaders
// of that class.
#ifndef MIXMATCH_MODEL_EVAL_DIVERSITY_H_
#define MIXMATCH_MODEL_EVAL_DIVERSITY_H_

#include <cstdint>
#include <vector>

#include "absl/types/span.h"
#include "model/nn/tensor.h"

namespace mixmatch::eval {

struct DiversityOptions {
  int diversity_pairs = 200;     // default 200 (S_d)
  int multimodality_pairs = 20;  // default 20 per class (S_l)
  uint64_t seed = 1;             // default 1
};

// Mean L2 distance of S_d random pairs of distinct rows; 0 with fewer than 2 rows.
double Diversity(const nn::MatD& features, const DiversityOptions& options = {});

struct Multimodality {
  std::vector<int> class_ids;     // (N) classes in the order given
  std::vector<double> per_class;  // (N) mean distance of that class's pairs; NaN when skipped
  double mean = 0;                // over the classes that have pairs (0 when none)
};

// class_of[i] is the class of row i. REQUIRES: class_of.size() == features.rows().
Multimodality ComputeMultimodality(const nn::MatD& features, absl::Span<const int> class_of,
                                   const std::vector<int>& class_ids,
                                   const DiversityOptions& options = {});

}  // namespace mixmatch::eval

#endif  // MIXMATCH_MODEL_EVAL_DIVERSITY_H_
