// Pictures beside the numbers of a report: for each class, PNG strips of the sequences with the
// best, the median and the worst AFD (leader, recorded follower, generated follower), so that a
// figure can be checked by eye. Used by `evaluate --pictures` and `reproduce`.
#ifndef MIXMATCH_TOOLS_TRAIN_STRIPS_H_
#define MIXMATCH_TOOLS_TRAIN_STRIPS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/data/motion.h"
#include "model/data/skeleton.h"
#include "model/util/json.h"

namespace mixmatch::tools {

// One evaluated sequence, in metres in the camera frame (Y up).
struct EvaluatedSequence {
  std::string id;
  int class_id = -1;
  double afd = 0;
  const Frames* leader = nullptr;
  const Frames* truth = nullptr;
  const Frames* generated = nullptr;
};

// Writes DIR/<class>-best.png, -median.png and -worst.png for every class of `class_ids`
// that has sequences (fewer when a class has fewer than three), each a contact sheet of 6
// frames with the recorded and the generated follower. Returns a JSON array of {"class",
// "rank", "id", "afd", "file"} (file relative to DIR) and the Markdown lines that show them.
struct Strips {
  Json index = Json::Array();
  std::string markdown;
};
absl::StatusOr<Strips> WriteAfdStrips(const std::string& dir,
                                      const std::vector<EvaluatedSequence>& seqs,
                                      const std::vector<int>& class_ids,
                                      const std::vector<std::string>& class_names,
                                      const Skeleton& skeleton);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_STRIPS_H_
