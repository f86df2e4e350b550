// The minimal CLI (client/cli.h) against an in-process server.
#ifdef MIXMATCH_HAVE_CLIENT

#include "client/client.h"

#include <sstream>

#include "client/cli.h"
#include "gtest/gtest.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::testing {
namespace {

int Cli(const std::vector<std::string>& args, std::string* out, std::string* err) {
  std::ostringstream o, e;
  const int code = client::RunCli(args, o, e);
  *out = o.str();
  *err = e.str();
  return code;
}

TEST_F(ServerFixture, CliHealthModelsAndStream) {
  WriteTinyModel(root_, "tiny", "1", 4, true, 1);
  StartServer();
  const std::string server = "--server=127.0.0.1:" + std::to_string(server_->port());
  std::string out, err;
  EXPECT_EQ(Cli({server, "health"}, &out, &err), 0) << err;
  EXPECT_EQ(out, "SERVING\n");
  EXPECT_EQ(Cli({server, "models"}, &out, &err), 0) << err;
  EXPECT_NE(out.find("tiny/1 (default)  online  15 fps"), std::string::npos) << out;

  // A leader file as `mixmatch-train data export --format json --units metres` writes it.
  const Frames leader = SyntheticLeader(12);
  Json j = Json::Object();
  j.set("fps", 15.0);
  j.set("units", "metres");
  Json rows = Json::Array();
  for (int t = 0; t < leader.rows(); ++t) {
    Json row = Json::Array();
    for (int i = 0; i < leader.cols(); ++i) row.push_back(static_cast<double>(leader(t, i)));
    rows.push_back(std::move(row));
  }
  j.set("leader", std::move(rows));
  const std::string in = root_ + "/leader.json", result = root_ + "/follower.json";
  ASSERT_TRUE(WriteFileAtomic(in, j.Dump()).ok());
  EXPECT_EQ(
      Cli({server, "stream", "--in", in, "--model", "tiny", "--label", "pushing", "--out", result},
          &out, &err),
      0)
      << err;
  EXPECT_NE(out.find("received 12 follower frames, dropped 0"), std::string::npos) << out;
  EXPECT_NE(out.find("latency end-to-end: p50"), std::string::npos) << out;
  auto text = ReadFileToString(result);
  ASSERT_TRUE(text.ok());
  auto parsed = Json::Parse(*text);
  ASSERT_TRUE(parsed.ok());
  ASSERT_NE(parsed->find("follower"), nullptr);
  EXPECT_EQ(parsed->find("follower")->items().size(), 12u);
  EXPECT_EQ(parsed->find("joints")->items().size(), 15u);

  // Errors: usage (2), unknown class (1, naming the field), unknown model (1).
  EXPECT_EQ(Cli({server, "stream", "--in", in}, &out, &err), 2);
  EXPECT_EQ(Cli({server, "bogus"}, &out, &err), 2);
  EXPECT_EQ(
      Cli({server, "stream", "--in", in, "--model", "tiny", "--label", "dancing", "--out", result},
          &out, &err),
      1);
  EXPECT_NE(err.find("INVALID_ARGUMENT"), std::string::npos) << err;
  EXPECT_NE(err.find("class_names[0]"), std::string::npos) << err;
  EXPECT_EQ(
      Cli({server, "stream", "--in", in, "--model", "nope", "--label", "pushing", "--out", result},
          &out, &err),
      1);
  EXPECT_NE(err.find("NOT_FOUND"), std::string::npos) << err;
}

TEST(Summarize, NearestRankPercentiles) {
  std::vector<double> v;
  for (int i = 1; i <= 100; ++i) v.push_back(i);
  const client::LatencySummary s = client::Summarize(v);
  EXPECT_EQ(s.count, 100);
  EXPECT_EQ(s.p50, 50);
  EXPECT_EQ(s.p95, 95);
  EXPECT_EQ(s.p99, 99);
  EXPECT_EQ(s.max, 100);
  EXPECT_EQ(client::Summarize({}).count, 0);
}

TEST(ParseLabel, NamesOrNumbers) {
  auto a = client::ParseLabel("0,1,0.5");
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->values_size(), 3);
  auto b = client::ParseLabel("shaking_hands=1,hugging");
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->class_names_size(), 2);
  EXPECT_FALSE(client::ParseLabel("").ok());
}

}  // namespace
}  // namespace mixmatch::testing

#endif  // MIXMATCH_HAVE_CLIENT
