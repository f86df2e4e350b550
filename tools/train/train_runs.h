// Running `train` from a command that runs it many times (reproduce, protocol): one status line
// (runs, epochs, ETA) redrawn as the train command reports its epochs, the stream that sends the
// train command's output to the run's train.out and its epoch lines to the progress, and one
// resumable run in a directory.
#ifndef MIXMATCH_TOOLS_TRAIN_TRAIN_RUNS_H_
#define MIXMATCH_TOOLS_TRAIN_TRAIN_RUNS_H_

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <ostream>
#include <streambuf>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "tools/train/command.h"

namespace mixmatch::tools {

class Progress {
 public:
  // tty: redraw one status line; otherwise (a log file) print the status at run ends only.
  Progress(std::ostream* out, int64_t total_epochs, bool tty)
      : out_(out), total_(total_epochs), tty_(tty) {}
  void StartRun(const std::string& name, int epochs) {
    name_ = name;
    run_epochs_ = epochs;
    run_done_ = 0;
  }
  // The train command finished epoch `e` of the current run (or resumed at it).
  void Epoch(int e, bool resumed) {
    const int64_t delta = std::max(0, e - run_done_);
    run_done_ = std::max(run_done_, e);
    if (resumed) {
      skipped_ += delta;
    } else {
      done_ += delta;
    }
    Draw();
  }
  // The run ended early (converged) or was already done: its remaining epochs are not due.
  void EndRun() {
    skipped_ += std::max(0, run_epochs_ - run_done_);
    run_done_ = run_epochs_;
    Draw();
  }
  void Line(const std::string& s) {
    if (!tty_) {
      *out_ << s << "  [" << Status() << "]\n" << std::flush;
      return;
    }
    *out_ << "\r\033[K" << s << "\n" << std::flush;
  }

 private:
  std::string Status() const {
    const int64_t due = std::max<int64_t>(1, total_ - skipped_);
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    if (total_ - skipped_ <= 0) {  // every run was done before (or ended early)
      return absl::StrFormat("100%% of the epochs, elapsed %s, ETA %s", Duration(secs),
                             Duration(0));
    }
    return absl::StrFormat("%.0f%% of the epochs, elapsed %s, ETA %s",
                           100.0 * std::min<int64_t>(done_, due) / due, Duration(secs),
                           done_ > 0 ? Duration(secs / done_ * (due - done_)) : "?");
  }
  void Draw() {
    if (!tty_) return;
    const int64_t due = std::max<int64_t>(1, total_ - skipped_);
    const double frac =
        total_ - skipped_ <= 0 ? 1.0 : std::min(1.0, static_cast<double>(done_) / due);
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    const std::string eta = frac >= 1.0 ? Duration(0)
                            : done_ > 0 ? Duration(secs / done_ * (due - done_))
                                        : "?";
    const int width = 30, fill = static_cast<int>(frac * width);
    *out_ << "\r\033[K[" << std::string(fill, '#') << std::string(width - fill, '.') << "] "
          << absl::StrFormat("%3.0f%%  %s epoch %d/%d  elapsed %s  ETA %s", 100 * frac, name_,
                             run_done_, run_epochs_, Duration(secs), eta)
          << std::flush;
  }
  std::ostream* out_;
  const int64_t total_;
  const bool tty_;
  int64_t done_ = 0, skipped_ = 0;
  std::string name_;
  int run_epochs_ = 0, run_done_ = 0;
  const std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

// The train command's output: to the run's train.out, and "epoch N/M" lines to the progress.
class TeeBuf : public std::streambuf {
 public:
  TeeBuf(std::ostream* file, Progress* progress, bool resumed)
      : file_(file), progress_(progress), resumed_(resumed) {}

 protected:
  int overflow(int c) override {
    if (c == EOF) return 0;
    file_->put(static_cast<char>(c));
    if (c == '\n') {
      int e = 0;
      if (line_.rfind("epoch ", 0) == 0 &&
          absl::SimpleAtoi(line_.substr(6, line_.find('/') - 6), &e)) {
        progress_->Epoch(e, false);
      } else if (line_.rfind("resumed at epoch ", 0) == 0 &&
                 absl::SimpleAtoi(line_.substr(17), &e) && resumed_) {
        progress_->Epoch(e, true);
      }
      line_.clear();
    } else {
      line_ += static_cast<char>(c);
    }
    return c;
  }

 private:
  std::ostream* file_;
  Progress* progress_;
  const bool resumed_;
  std::string line_;
};

// The newest ckpt-EEEEEE.safetensors of a run directory (epoch, path), or (0, "").
std::pair<int, std::string> NewestCheckpoint(const std::string& dir);

// Runs `train` with train_argv (which names --out dir) in `dir`: resumed from the newest
// checkpoint there when one exists, else from scratch (a log or best checkpoint of a run that
// never reached a checkpoint is removed first). Its output goes to dir/train.out, its epochs to
// `progress` under `name` (of `epochs` epochs). Internal error with the train command's message
// when it fails.
absl::Status TrainInDir(const std::string& dir, std::vector<std::string> train_argv,
                        const std::string& name, int epochs, Progress* progress);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_TRAIN_RUNS_H_
