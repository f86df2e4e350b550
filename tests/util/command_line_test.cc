#include "model/util/command_line.h"

#include <string>
#include <vector>

#include "gtest/gtest.h"

namespace mixmatch {
namespace {

FlagSpec Spec() {
  FlagSpec spec;
  spec.values = {"out", "epochs"};
  spec.switches = {"help", "json"};
  return spec;
}

TEST(CommandLine, ValuesSwitchesAndPositionalWords) {
  auto a =
      ParsedArgs::Parse({"stats", "--out", "x.json", "--epochs=30", "--json", "-", "--"}, Spec());
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->Get("out"), "x.json");
  EXPECT_EQ(*a->GetInt("epochs", 1), 30);
  EXPECT_TRUE(a->Has("json"));
  EXPECT_EQ(a->Get("json"), "true");
  EXPECT_FALSE(a->Has("help"));
  EXPECT_EQ(a->Get("missing", "default"), "default");
  EXPECT_EQ(*a->GetInt("missing", 7), 7);
  EXPECT_EQ(a->positional(), (std::vector<std::string>{"stats", "-", "--"}));
  ASSERT_EQ(a->in_order().size(), 3u);
  EXPECT_EQ(a->in_order()[1].first, "epochs");
  // An empty inline value is a value; the last of a repeated flag counts.
  auto b = ParsedArgs::Parse({"--out=", "--out", "y", "-h"}, Spec());
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->Get("out", "unset"), "y");
  EXPECT_TRUE(b->Has("help"));  // -h is --help where help is a switch
}

TEST(CommandLine, ErrorsNameTheFlag) {
  for (const auto& [argv, want] : std::vector<std::pair<std::vector<std::string>, std::string>>{
           {{"--bogus", "1"}, "unknown flag --bogus"},
           {{"--out"}, "--out needs a value"},
           {{"--json=yes"}, "--json takes no value"}}) {
    auto a = ParsedArgs::Parse(argv, Spec());
    ASSERT_FALSE(a.ok()) << want;
    EXPECT_EQ(a.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(a.status().message(), want);
  }
  auto a = ParsedArgs::Parse({"--epochs", "ten"}, Spec());
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->GetInt("epochs", 1).status().message(), "--epochs: 'ten' is not an integer");
  // Without "help" among the switches, -h is a word like any other.
  FlagSpec no_help;
  no_help.any_value = true;
  auto c = ParsedArgs::Parse({"-h", "--anything", "v"}, no_help);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->positional(), std::vector<std::string>{"-h"});
  EXPECT_EQ(c->Get("anything"), "v");
}

}  // namespace
}  // namespace mixmatch
