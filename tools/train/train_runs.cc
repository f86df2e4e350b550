#include "tools/train/train_runs.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "tools/train/train_command.h"

namespace mixmatch::tools {

namespace fs = std::filesystem;

std::pair<int, std::string> NewestCheckpoint(const std::string& dir) {
  std::pair<int, std::string> best{0, ""};
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    int epoch = 0;
    if (name.rfind("ckpt-", 0) == 0 && name.size() > 17 &&
        absl::SimpleAtoi(name.substr(5, name.size() - 5 - 12), &epoch) && epoch > best.first) {
      best = {epoch, e.path().string()};
    }
  }
  return best;
}

absl::Status TrainInDir(const std::string& dir, std::vector<std::string> train_argv,
                        const std::string& name, int epochs, Progress* progress) {
  std::error_code ec;
  const auto [resume_epoch, resume] = NewestCheckpoint(dir);
  if (!resume.empty()) {
    train_argv.push_back("--resume");
    train_argv.push_back(resume);
  } else {
    fs::remove(dir + "/log.jsonl", ec);  // a run that never reached a checkpoint restarts
    fs::remove(dir + "/best.safetensors", ec);
  }
  std::ofstream file(dir + "/train.out", std::ios::app);
  progress->StartRun(name, epochs);
  TeeBuf tee(&file, progress, !resume.empty());
  std::ostream tee_out(&tee);
  std::ostringstream train_err;
  const int rc = RunTrainCommand(train_argv, tee_out, train_err);
  file << train_err.str();
  if (rc != 0) {
    progress->Line("");
    return absl::InternalError(absl::StrCat(name, ": train failed (exit ", rc,
                                            "): ", train_err.str(), "(log: ", dir, "/train.out)"));
  }
  progress->EndRun();
  return absl::OkStatus();
}

}  // namespace mixmatch::tools
