#include "client/cli.h"

#include <map>
#include <set>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/client.h"

namespace mixmatch::client {
namespace {

constexpr char kUsage[] =
    "usage: mixmatch [--server HOST:PORT] [--timeout SECONDS] COMMAND [flags]\n"
    "  health [--service NAME]   serving status (exit 0 SERVING, 3 otherwise)\n"
    "  models                    the server's model versions\n"
    "  stream --in FILE --model M [--version V] --label L --out FILE [--fps F] [--realtime]\n"
    "                            replay a leader motion (JSON with \"leader\", as written by\n"
    "                            `mixmatch-train data export --format json --units metres`)\n"
    "flags: --server (default localhost:50051), --timeout (default 10 s for unary calls),\n"
    "       --token T (bearer token), --tls-ca FILE (TLS, trusting this CA)\n"
    "--label: class names (pushing | shaking_hands=1,hugging=1) or N numbers (0,1,0,0,0,0)\n"
    "exit codes: 0 ok, 1 failure, 2 usage, 3 not serving\n";

// --name value / --name=value / --switch; positional words in order.
struct Parsed {
  std::map<std::string, std::string> flags;
  std::vector<std::string> words;
};

bool Parse(const std::vector<std::string>& args, const std::set<std::string>& switches, Parsed* p,
           std::string* error) {
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a.rfind("--", 0) != 0) {
      p->words.push_back(a);
      continue;
    }
    std::string name = a.substr(2);
    if (const size_t eq = name.find('='); eq != std::string::npos) {
      p->flags[name.substr(0, eq)] = name.substr(eq + 1);
    } else if (switches.count(name) > 0) {
      p->flags[name] = "1";
    } else if (i + 1 < args.size()) {
      p->flags[name] = args[++i];
    } else {
      *error = "--" + name + " needs a value";
      return false;
    }
  }
  return true;
}

const char* StatusName(HealthStatus s) {
  switch (s) {
    case grpc::health::v1::HealthCheckResponse::SERVING:
      return "SERVING";
    case grpc::health::v1::HealthCheckResponse::NOT_SERVING:
      return "NOT_SERVING";
    case grpc::health::v1::HealthCheckResponse::SERVICE_UNKNOWN:
      return "SERVICE_UNKNOWN";
    default:
      return "UNKNOWN";
  }
}

int Fail(std::ostream& err, const absl::Status& s) {
  err << "error: " << absl::StatusCodeToString(s.code()) << ": " << s.message() << "\n";
  return 1;
}

}  // namespace

int RunCli(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  Parsed p;
  std::string error;
  if (!Parse(args, {"realtime", "help"}, &p, &error)) {
    err << "error: " << error << "\n" << kUsage;
    return 2;
  }
  if (p.flags.count("help") > 0) {
    out << kUsage;
    return 0;
  }
  if (p.words.size() != 1) {
    err << kUsage;
    return 2;
  }
  static const std::map<std::string, std::set<std::string>> kFlags = {
      {"health", {"server", "timeout", "token", "tls-ca", "service"}},
      {"models", {"server", "timeout", "token", "tls-ca"}},
      {"stream",
       {"server", "timeout", "token", "tls-ca", "in", "model", "version", "label", "out", "fps",
        "realtime"}},
  };
  const std::string& cmd = p.words[0];
  const auto known = kFlags.find(cmd);
  if (known == kFlags.end()) {
    err << "error: unknown command \"" << cmd << "\"\n" << kUsage;
    return 2;
  }
  for (const auto& [name, value] : p.flags) {
    if (known->second.count(name) == 0) {
      err << "error: unknown flag --" << name << " for " << cmd << "\n" << kUsage;
      return 2;
    }
  }
  auto get = [&](const std::string& name, const std::string& def = "") {
    auto it = p.flags.find(name);
    return it == p.flags.end() ? def : it->second;
  };
  double timeout_s = 10;
  if (!absl::SimpleAtod(get("timeout", "10"), &timeout_s) || !(timeout_s > 0)) {
    err << "error: --timeout must be a positive number of seconds\n";
    return 2;
  }
  const absl::Duration timeout = absl::Seconds(timeout_s);
  ConnectOptions co;
  co.token = get("token");
  co.tls_ca_file = get("tls-ca");
  auto connected = Client::Connect(get("server", "localhost:50051"), co);
  if (!connected.ok()) return Fail(err, connected.status());
  const std::unique_ptr<Client>& client = *connected;

  if (cmd == "health") {
    auto s = client->Health(get("service"), timeout);
    if (!s.ok()) return Fail(err, s.status());
    out << StatusName(*s) << "\n";
    return *s == grpc::health::v1::HealthCheckResponse::SERVING ? 0 : 3;
  }
  if (cmd == "models") {
    auto list = client->ListModels(timeout);
    if (!list.ok()) return Fail(err, list.status());
    for (const pb::ModelDescription& m : list->models()) {
      out << absl::StrFormat("%s/%s%s  %s  %g fps  window %d  lookahead %d  classes %s\n", m.name(),
                             m.version(), m.is_default() ? " (default)" : "",
                             m.variant() == pb::VARIANT_ONLINE ? "online" : "offline",
                             m.native_fps(), m.window(), m.lookahead(),
                             absl::StrJoin(m.class_names(), ","));
    }
    return 0;
  }
  // stream
  for (const char* required : {"in", "model", "label", "out"}) {
    if (get(required).empty()) {
      err << "error: stream needs --" << required << "\n" << kUsage;
      return 2;
    }
  }
  auto label = ParseLabel(get("label"));
  if (!label.ok()) {
    err << "error: " << label.status().message() << "\n";
    return 2;
  }
  auto motion = ReadLeaderJson(get("in"));
  if (!motion.ok()) return Fail(err, motion.status());
  if (motion->units != "metres") {
    err << "error: " << get("in") << " is in units \"" << motion->units
        << "\"; the server expects metres (export with --units metres)\n";
    return 1;
  }
  auto model = client->Describe(get("model"), get("version"), timeout);
  if (!model.ok()) return Fail(err, model.status());
  StreamOptions o;
  o.model = get("model");
  o.version = get("version");
  o.label = *label;
  o.fps = motion->fps;
  if (p.flags.count("fps") > 0 && (!absl::SimpleAtod(get("fps"), &o.fps) || !(o.fps > 0))) {
    err << "error: --fps must be a positive number\n";
    return 2;
  }
  o.realtime = p.flags.count("realtime") > 0;
  o.client_id = "mixmatch-cli";
  auto result = client->Stream(o, motion->leader);
  if (!result.ok()) return Fail(err, result.status());
  if (auto s = WriteReactionJson(get("out"), *model, *motion, *result); !s.ok()) {
    return Fail(err, s);
  }
  out << absl::StrFormat(
      "model %s/%s (native %g fps, lookahead %d); streamed %d frames at %g fps%s\n",
      result->started.model_name(), result->started.model_version(), result->started.native_fps(),
      result->started.lookahead(), result->sent, o.fps, o.realtime ? " (real time)" : "");
  out << absl::StrFormat("received %d follower frames, dropped %d; wrote %s\n",
                         result->frames.size(), result->dropped, get("out"));
  out << "latency end-to-end: " << FormatLatency(Summarize(result->end_to_end_seconds)) << "\n";
  out << "latency in server:  " << FormatLatency(Summarize(result->server_seconds)) << "\n";
  return 0;
}

}  // namespace mixmatch::client
