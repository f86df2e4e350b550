#include "model/util/json.h"

#include <string>

#include "gtest/gtest.h"

namespace mixmatch {
namespace {

TEST(Json, RoundTrip) {
  Json j = Json::Object();
  j.set("name", "mix \"match\"\n");
  j.set("n", 42);
  j.set("x", 0.125);
  j.set("ok", true);
  j.set("none", Json());
  Json arr = Json::Array();
  arr.push_back(1);
  arr.push_back("two");
  j.set("list", std::move(arr));
  for (int indent : {-1, 2}) {
    absl::StatusOr<Json> back = Json::Parse(j.Dump(indent));
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(back->Dump(), j.Dump());
  }
  EXPECT_EQ(j.find("n")->as_number(), 42);
  EXPECT_EQ(j.find("missing"), nullptr);
  EXPECT_EQ(Json::Parse("\"\\u00e9\"")->as_string(), "\xc3\xa9");
}

// Dump of what Parse read from a Dump gives the same text, also where nine significant digits
// round a fraction to an integer (fuzz/json_fuzz.cc found 9999999999.9196: "1e+10", then
// "10000000000").
TEST(Json, DumpIsStableUnderParse) {
  for (const char* text : {"{\"__metadata__\":9999999999.9196}", "[0.1,123456789.5,-2.5e-7,1e300]",
                           "[99999999999999.99,0.30000000000000004,4294967296.4]"}) {
    absl::StatusOr<Json> j = Json::Parse(text);
    ASSERT_TRUE(j.ok()) << j.status();
    const std::string once = j->Dump();
    absl::StatusOr<Json> again = Json::Parse(once);
    ASSERT_TRUE(again.ok()) << again.status();
    EXPECT_EQ(again->Dump(), once) << text;
  }
  EXPECT_EQ(Json::Parse("[9999999999.9196]")->Dump(), "[10000000000]");
}

TEST(Json, MalformedInputIsAnError) {
  for (const char* bad :
       {"", "{", "[1,", "{\"a\" 1}", "{\"a\":1,}", "tru", "\"abc", "1 2", "[1]]",
        "{\"a\":1,\"a\":2}", "\"\\x\"", "\"\\u12\"", "-", "01x", "{1:2}", "\"a\nb\""}) {
    absl::StatusOr<Json> j = Json::Parse(bad);
    EXPECT_FALSE(j.ok()) << "accepted: " << bad;
    if (!j.ok()) {
      EXPECT_NE(std::string(j.status().message()).find("at byte"), std::string::npos);
    }
  }
}

TEST(Json, DepthIsBounded) {
  const std::string deep = std::string(100000, '[') + std::string(100000, ']');
  EXPECT_FALSE(Json::Parse(deep).ok());
  EXPECT_TRUE(Json::Parse("[[[[1]]]]", 8).ok());
  EXPECT_FALSE(Json::Parse("[[[[1]]]]", 2).ok());
}

TEST(Json, ManyKeysParseInLinearTime) {
  // 50k distinct keys: a quadratic duplicate check would take minutes; this takes milliseconds.
  std::string text = "{";
  for (int i = 0; i < 50000; ++i) text += (i ? ",\"k" : "\"k") + std::to_string(i) + "\":0";
  text += "}";
  absl::StatusOr<Json> j = Json::Parse(text);
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ(j->members().size(), 50000u);
  EXPECT_FALSE(Json::Parse(text.substr(0, text.size() - 1) + ",\"k7\":1}").ok());
}

}  // namespace
}  // namespace mixmatch
