// `mixmatch-train protocol ...`: test AFD on SBU under an honest protocol that loses no training
// data, and under the reference code's own protocol (labelled "test-selected"), over the 7
// leave-one-subject-out folds and several seeds, with 95% confidence intervals.
//
//   mixmatch-train protocol --sbu DIR --out DIR [--variants full,online] [--folds 1,...]
//                           [--seeds 1,2,3] [--epochs N] [--inner I] [--inner-every E]
//                           [--grid G] [--ema-decay D] [--window W] [--config FILE]
//                           [--sizes reference|tiny] [--commit TEXT] [--no-train]
//
// For every variant (full: the offline model; online: the causal, local-attention model the
// server streams, as shipped) and test subject K:
//   1. Inner cross-validation, inside the training subjects only: for I validation subjects V
//      (K+1, K+2, ... mod 7) the model trains on the sequences with neither K nor V for N
//      epochs (seed = the first seed) and V is scored every E epochs
//      (OUT/runs/VARIANT/foldK/innerV). The epoch budget B(K) is the multiple of G whose mean
//      over the I validation curves is lowest (ties: the smaller). The test subject is never
//      read.
//   2. For every seed S: training on every sequence without K (nothing is carved out) for N
//      epochs, K scored after every epoch, a checkpoint every G epochs
//      (OUT/runs/VARIANT/foldK/seedS). The training does not depend on those scores (no early
//      stopping, a constant learning rate), so the run's state at epoch B(K) is the model trained
//      for B(K) epochs and scored once:
//        honest:        the checkpoint of epoch B(K) on the test subject;
//        test-selected: the single epoch with the lowest mean test AFD, per class the values at
//                       that epoch (the reference code's rule, there over 2000 epochs; a
//                       selection on the test data, for comparison with the paper only).
//      result.json there holds both; the checkpoints other than B(K)'s are then removed.
// The generator the runs report is the weight average of ema_decay D (TrainConfig::ema_decay;
// default 0.99, 0 = off). Training does not depend on it, so the same runs also score the
// trained weights ("validation_afd_trained" in their logs): that reading gets its own budget
// from the same inner runs and appears as VARIANT-trained ("no weight average",
// result-trained.json), a measurement of what the average buys at no extra training.
// With every seed of a fold finished, the seeds' honest checkpoints are also scored as one model,
// the followers' poses averaged over them frame by frame ("ensemble"; no seed CI: one figure).
// "Mean" is everywhere the mean of the six class AFDs (gan::Evaluation::mean_afd). A class's
// pooled AFD weighs every test sequence of the 7 folds alike; "mean over folds" averages the
// folds' class AFDs. Per class, the 95% confidence interval is over the seeds (Student t).
// The nearest-neighbour baseline (gan/nearest_neighbour.h: within the class, the same training
// pool as the model) and the sequences the data layer flags (left/right labels mirrored at the
// start, or a follower still behind the leader after normalisation) are reported beside them;
// the honest figures are also given without the flagged sequences.
//
// Runs with result.json are done and skipped; an interrupted run resumes from its newest
// checkpoint (rerun the command with the same flags). --no-train reports the finished runs
// only. Writes OUT/report.md, OUT/results.json, OUT/afd_per_class.svg and OUT/budget.svg.
#ifndef MIXMATCH_TOOLS_TRAIN_PROTOCOL_COMMAND_H_
#define MIXMATCH_TOOLS_TRAIN_PROTOCOL_COMMAND_H_

#include <map>
#include <ostream>
#include <string>
#include <vector>

#include "model/util/json.h"

namespace mixmatch::tools {

// The mean of the finite values of v and the half-width of its two-sided 95% confidence
// interval, mean +- t(0.975, n-1) s / sqrt(n) (s: the sample standard deviation); n counts the
// finite values. half_width is NaN for n < 2, mean NaN for n = 0.
struct MeanCi {
  double mean = 0, half_width = 0;
  int n = 0;
};
MeanCi MeanWithCi(const std::vector<double>& v);
// {"mean", "ci95" (null when undefined), "n"}.
Json MeanCiJson(const MeanCi& m);

// The epoch budget of the inner cross-validation: among the epochs that are multiples of `grid`
// and have a value in every curve (epoch -> mean validation AFD), the one with the lowest mean
// over the curves (ties: the smaller epoch); 0 when there is none.
int ChooseBudget(const std::vector<std::map<int, double>>& curves, int grid);

// argv excludes "protocol". Returns the exit code (0 ok, 1 failure, 2 usage).
int RunProtocolCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_PROTOCOL_COMMAND_H_
