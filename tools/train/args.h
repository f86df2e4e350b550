// Minimal command-line parsing for the tools: "--key value", "--key=value" and "--flag".
#ifndef MIXMATCH_TOOLS_TRAIN_ARGS_H_
#define MIXMATCH_TOOLS_TRAIN_ARGS_H_

#include <map>
#include <set>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace mixmatch::tools {

class Args {
 public:
  // `flags` are the options that take no value; every other --option takes one.
  // Unknown options are an error (InvalidArgument naming the option).
  static absl::StatusOr<Args> Parse(const std::vector<std::string>& argv,
                                    const std::set<std::string>& value_options,
                                    const std::set<std::string>& flags);

  bool Has(const std::string& key) const { return values_.count(key) > 0; }
  std::string Get(const std::string& key, const std::string& def = "") const;
  absl::StatusOr<int> GetInt(const std::string& key, int def) const;
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::map<std::string, std::string> values_;
  std::vector<std::string> positional_;
};

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_ARGS_H_
