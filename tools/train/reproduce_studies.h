// The studies of `mixmatch-train reproduce` that need a recognition network: FID per class
// (Table 2) and recognition accuracy of generated motion, and the Interaction Mix study
// (class probabilities of mixed and negative labels; diversity and accuracy against the label
// scale).
//
// The feature extractor is one eval::Recognizer trained on the followers of every real SBU
// sequence of the six classes (the field's convention: an evaluation network trained on real
// data; no generator sees it). Generated motion is pooled over the folds' test sets, each
// from that fold's model (the honest checkpoint); the real reference set is every real
// follower of the class.
#ifndef MIXMATCH_TOOLS_TRAIN_REPRODUCE_STUDIES_H_
#define MIXMATCH_TOOLS_TRAIN_REPRODUCE_STUDIES_H_

#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/eval/recognizer.h"
#include "model/util/json.h"
#include "tools/train/evaluate_command.h"

namespace mixmatch::tools {

// A variant's trained generator per fold (path of its honest checkpoint) and the fold's data.
struct FoldModels {
  std::map<int, std::string> checkpoint;  // fold -> checkpoint path
};

struct FidResult {
  std::vector<double> fid;       // per class (paper order)
  double fid_all = 0;            // all classes pooled
  std::vector<double> accuracy;  // recognition accuracy of the generated motion per class
  double accuracy_all = 0;
  int generated = 0;  // sequences
};

// FID of one variant's generated test-fold motion against the real followers.
absl::StatusOr<FidResult> ComputeFid(const eval::Recognizer& recognizer,
                                     const std::map<int, EvalData>& data, const FoldModels& models);

struct MixRow {
  int a = 0, b = 0;           // class indices: label e_a + sign * e_b
  double sign = 1;            // +1 mix, -1 negative
  std::vector<double> probs;  // mean recognizer probability per class
  int sequences = 0;          // leaders (test sequences of classes a and b)
};

struct ScaleRow {
  double scale = 1;
  double diversity = 0;  // of the generated features (200 pairs, seeded)
  double accuracy = 0;   // recognition accuracy against each leader's own class
};

struct MixStudy {
  std::vector<MixRow> mixes;  // every pair, +1 and -1
  std::vector<ScaleRow> scales;
  double real_diversity = 0;  // of the real followers, for reference
};

// The full model's Interaction Mix study over the folds' test leaders.
absl::StatusOr<MixStudy> RunMixStudy(const eval::Recognizer& recognizer,
                                     const std::map<int, EvalData>& data, const FoldModels& models,
                                     const std::vector<double>& scales);

// The paper's Figures 6 and 7: the generator's embedding "just after the concatenation of the
// hierarchical BiLSTM outputs" (the encoder output, E per frame), averaged over the valid frames
// of each sequence, for every sequence of the data set with its one-hot label, through one
// fold's model; its t-SNE map, and the 5-nearest-neighbour class purity of the embedding itself
// and of the map (1 = classes apart).
struct EmbeddingMap {
  int fold = 0;
  std::vector<double> x, y;  // the map
  std::vector<int> group;    // label index of each point
  double purity_embedding = 0, purity_map = 0;
};
absl::StatusOr<EmbeddingMap> EmbeddingTsne(const EvalData& data, int fold,
                                           const std::string& checkpoint);

Json FidJson(const FidResult& f);
Json MixJson(const MixStudy& m, const std::vector<std::string>& class_names);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_REPRODUCE_STUDIES_H_
