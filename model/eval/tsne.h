// t-SNE (van der Maaten and Hinton 2008), exact O(M^2) form, for pictures of a few hundred
// embeddings (the paper's Figures 6 and 7), and a k-nearest-neighbour class purity that puts a
// number on how well classes separate in an embedding.
//
// M = points, F = input dimensions. Input (M, F); output (M, 2).
// Affinities: Gaussian per point with its bandwidth found by bisection so that the perplexity
// of P(.|i) equals `perplexity` (clamped to (M - 1) / 3); P = (P(j|i) + P(i|j)) / 2M.
// Optimisation: gradient descent with momentum 0.5 for the first 250 iterations, then 0.8;
// early exaggeration 12 for the first 250; gains as in the reference implementation; start
// from N(0, 1e-4) drawn from nn::Rng(seed). Deterministic for the same input and seed.
#ifndef MIXMATCH_MODEL_EVAL_TSNE_H_
#define MIXMATCH_MODEL_EVAL_TSNE_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "model/nn/tensor.h"

namespace mixmatch::eval {

struct TsneOptions {
  double perplexity = 30;      // default 30
  int iterations = 1000;       // default 1000
  double learning_rate = 200;  // default 200
  uint64_t seed = 1;           // default 1
};

// InvalidArgument with fewer than 4 points or non-finite values.
absl::StatusOr<nn::MatD> Tsne(const nn::MatD& points, const TsneOptions& options = {});

// Share of points whose k nearest other points (Euclidean) have the point's class, averaged:
// 1 = classes perfectly separated; about the largest class share for unstructured points.
// REQUIRES: class_of.size() == points.rows(), k < points.rows().
double KnnClassPurity(const nn::MatD& points, const std::vector<int>& class_of, int k = 5);

}  // namespace mixmatch::eval

#endif  // MIXMATCH_MODEL_EVAL_TSNE_H_
