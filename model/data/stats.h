// Summary statistics of a loaded data set (what `mixmatch-train data stats` prints).
#ifndef MIXMATCH_MODEL_DATA_STATS_H_
#define MIXMATCH_MODEL_DATA_STATS_H_

#include <string>
#include <vector>

#include "model/data/leader.h"
#include "model/data/motion.h"
#include "model/util/json.h"

namespace mixmatch {

// {sequences, frames, length{min,max,mean}, per_class{...}, per_subject{...},
//  paper_classes{sequences, per_class}, leader{per class: A, B, overridden}}.
// class_names[k] names class id k + 1.
Json DatasetStats(const std::vector<MotionSequence>& seqs, const LeaderReport& leaders,
                  const std::vector<std::string>& class_names,
                  const std::vector<int>& paper_classes);

// A human-readable table of the same numbers.
std::string FormatDatasetStats(const Json& stats);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_STATS_H_
