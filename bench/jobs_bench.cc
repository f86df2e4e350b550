// jobs_bench: the throughput of one augmentation job on a running mixmatch-server.
//
//   jobs_bench --server HOST:PORT --model NAME [--version V] [--per-class 50] [--sbu-path DIR]
//              [--format sbu|json] [--seed S] [--token T] [--read]
//
// Submits a GenerateAugmentedSet job (per-class one-hot labels, SBU leaders of all sequences,
// the default perturbations off), watches it and prints, when it succeeds: the wall time from
// submission to SUCCEEDED, the server's own start-to-finish time and sequences per second;
// with --read also the time to read the whole result. Figures only; the exit status is 0 when
// the job succeeded.
#include <chrono>
#include <cstdio>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "grpcpp/grpcpp.h"
#include "mixmatch/v1/augment.grpc.pb.h"

namespace pb = ::mixmatch::v1;

namespace {

double Seconds(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Bearer token as call metadata (works on plaintext channels too).
void Authorize(grpc::ClientContext* ctx, const std::string& token) {
  if (!token.empty()) ctx->AddMetadata("authorization", "Bearer " + token);
}

}  // namespace

int main(int argc, char** argv) {
  std::map<std::string, std::string> flags = {
      {"server", "localhost:50051"}, {"per-class", "50"}, {"format", "sbu"}, {"seed", "1"}};
  bool read = false;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--read") {
      read = true;
      continue;
    }
    if (a.rfind("--", 0) != 0) {
      std::cerr << "error: unexpected argument " << a << "\n";
      return 2;
    }
    a = a.substr(2);
    if (const size_t eq = a.find('='); eq != std::string::npos) {
      flags[a.substr(0, eq)] = a.substr(eq + 1);
    } else if (i + 1 < argc) {
      flags[a] = argv[++i];
    } else {
      std::cerr << "error: --" << a << " needs a value\n";
      return 2;
    }
  }
  int per_class = 0;
  uint64_t seed = 0;
  if (flags["model"].empty() || !absl::SimpleAtoi(flags["per-class"], &per_class) ||
      per_class < 1 || !absl::SimpleAtoi(flags["seed"], &seed)) {
    std::cerr << "usage: jobs_bench --server HOST:PORT --model NAME [--version V] "
                 "[--per-class 50] [--sbu-path DIR] [--format sbu|json] [--seed S] [--token T] "
                 "[--read]\n";
    return 2;
  }
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  auto stub = pb::Augmentation::NewStub(
      grpc::CreateCustomChannel(flags["server"], grpc::InsecureChannelCredentials(), args));

  pb::GenerateAugmentedSetRequest req;
  pb::AugmentationSpec* spec = req.mutable_spec();
  spec->mutable_model()->set_name(flags["model"]);
  spec->mutable_model()->set_version(flags["version"]);
  spec->set_sequences_per_class(per_class);
  spec->mutable_sbu()->set_path(flags["sbu-path"]);
  spec->set_seed(seed);
  spec->set_format(flags["format"] == "json" ? pb::OUTPUT_FORMAT_JSON : pb::OUTPUT_FORMAT_SBU_TEXT);
  const auto t0 = std::chrono::steady_clock::now();
  pb::GenerateAugmentedSetResponse resp;
  {
    grpc::ClientContext ctx;
    Authorize(&ctx, flags["token"]);
    const grpc::Status s = stub->GenerateAugmentedSet(&ctx, req, &resp);
    if (!s.ok()) {
      std::cerr << "submit: " << s.error_code() << " " << s.error_message() << "\n";
      return 1;
    }
  }
  const auto t_submitted = std::chrono::steady_clock::now();
  std::printf("job %s: %lld sequences\n", resp.job().id().c_str(),
              static_cast<long long>(resp.job().total_sequences()));
  std::fflush(stdout);  // scripts read the id while the job runs
  pb::Job last;
  {
    grpc::ClientContext ctx;
    Authorize(&ctx, flags["token"]);
    pb::WatchJobRequest w;
    w.set_id(resp.job().id());
    auto reader = stub->WatchJob(&ctx, w);
    pb::Job j;
    while (reader->Read(&j)) {
      last = j;
      std::fprintf(stderr, "\r%s %lld/%lld", pb::JobState_Name(j.state()).c_str(),
                   static_cast<long long>(j.done_sequences()),
                   static_cast<long long>(j.total_sequences()));
    }
    std::fprintf(stderr, "\n");
    const grpc::Status s = reader->Finish();
    if (!s.ok()) {
      std::cerr << "watch: " << s.error_message() << "\n";
      return 1;
    }
  }
  const auto t_done = std::chrono::steady_clock::now();
  if (last.state() != pb::JOB_STATE_SUCCEEDED) {
    std::cerr << "job ended " << pb::JobState_Name(last.state()) << ": " << last.error() << "\n";
    return 1;
  }
  const double wall = Seconds(t0, t_done);
  const double server = (last.finished_unix_ms() - last.started_unix_ms()) * 1e-3;
  const double n = static_cast<double>(last.total_sequences());
  std::printf(
      "submit %.3f s; submit to SUCCEEDED %.3f s (%.1f sequences/s); server start to "
      "finish %.3f s (%.1f sequences/s); attempts %d\n",
      Seconds(t0, t_submitted), wall, n / wall, server, server > 0 ? n / server : 0.0,
      last.attempts());
  if (read) {
    const auto r0 = std::chrono::steady_clock::now();
    grpc::ClientContext ctx;
    Authorize(&ctx, flags["token"]);
    pb::ReadResultsRequest rr;
    rr.set_id(last.id());
    auto reader = stub->ReadResults(&ctx, rr);
    pb::AugmentedSample sample;
    int64_t count = 0, bytes = 0, frames = 0;
    while (reader->Read(&sample)) {
      ++count;
      bytes += static_cast<int64_t>(sample.data().size());
      frames += sample.frames();
    }
    const grpc::Status s = reader->Finish();
    std::printf("read %lld samples, %lld frames, %.1f MB in %.3f s (%s)\n",
                static_cast<long long>(count), static_cast<long long>(frames), bytes / 1e6,
                Seconds(r0, std::chrono::steady_clock::now()),
                s.ok() ? "ok" : s.error_message().c_str());
    if (!s.ok()) return 1;
  }
  return 0;
}
