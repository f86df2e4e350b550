// The command-line grammar every mixmatch program shares (mixmatch-train, mixmatch-server and
// the mixmatch client): "--name value", "--name=value", switches ("--name", no value; "-h" is
// --help where "help" is a switch), and positional words (anything else, "--" included). What
// each program knows (its flags, their types, its usage text) stays with it; this is the one
// tokenizer and the one set of errors.
//
//   FlagSpec spec;
//   spec.values = {"sbu", "out"};
//   spec.switches = {"help"};
//   auto args = ParsedArgs::Parse(argv, spec);
//   if (!args.ok()) ...  // InvalidArgument: "unknown flag --x", "--x needs a value",
//                        // "--x takes no value"
//   args->Get("out"), args->GetInt("epochs", 300), args->Has("help"), args->positional()
#ifndef MIXMATCH_MODEL_UTIL_COMMAND_LINE_H_
#define MIXMATCH_MODEL_UTIL_COMMAND_LINE_H_

#include <map>
#include <set>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace mixmatch {

struct FlagSpec {
  std::set<std::string> values;    // flags that take a value
  std::set<std::string> switches;  // flags that take none
  // True: every other --name takes a value too (a program whose flags depend on a command it
  // reads later checks the names itself).
  bool any_value = false;
};

class ParsedArgs {
 public:
  static absl::StatusOr<ParsedArgs> Parse(const std::vector<std::string>& argv,
                                          const FlagSpec& spec);

  bool Has(const std::string& name) const { return values_.count(name) > 0; }
  // The flag's value ("true" for a switch), or `def`.
  std::string Get(const std::string& name, const std::string& def = "") const;
  // InvalidArgument "--NAME: 'TEXT' is not an integer" for a malformed value.
  absl::StatusOr<int> GetInt(const std::string& name, int def) const;
  const std::map<std::string, std::string>& values() const { return values_; }
  // The flags in the order given (a flag given twice: both, its last value counts).
  const std::vector<std::pair<std::string, std::string>>& in_order() const { return in_order_; }
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::map<std::string, std::string> values_;
  std::vector<std::pair<std::string, std::string>> in_order_;
  std::vector<std::string> positional_;
};

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_UTIL_COMMAND_LINE_H_
