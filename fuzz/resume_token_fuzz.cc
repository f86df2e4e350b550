// A resume token from a client: the input's first byte picks the tiny model ("metric" or "raw",
// lookahead 1), the rest is a mixmatch.internal.SessionSnapshot. Its model identity is set to
// that model's (a token that names another model is refused before anything else is read, so
// the fuzzer would rarely get further), then ReactionSession::Restore; a restored session is
// fed 12 frames after its last seq (the batcher's stepping, as session_fuzz.cc), flushed and
// finished. Findings: crashes, out-of-bounds reads, undefined behaviour, hangs, and a stepper
// that refuses a state Restore let through.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "fuzz/fuzz_util.h"
#include "mixmatch/internal/session_snapshot.pb.h"
#include "server/session.h"

namespace {

using namespace mixmatch::server;  // NOLINT: the fuzz target mirrors server.cc
namespace nn = mixmatch::nn;
namespace gan = mixmatch::gan;
namespace ipb = ::mixmatch::internal;
using mixmatch::fuzz::TinyKind;

// Steps frames of a fresh session on `kind` (90 fps, forecast) and returns its snapshot after
// `frames` frames: the seeds.
std::string TokenAfter(TinyKind kind, int frames) {
  SessionOptions o;
  o.client_fps = 90;
  if (kind == TinyKind::kAxis) o.follower_start = {0.5f, 0.f, 1.5f};
  nn::Mat label = nn::Mat::Zero(1, 6);
  label(0, 2) = 1;
  auto s = ReactionSession::Create(mixmatch::fuzz::TinyModel(kind), label, o);
  if (!s.ok()) return "";
  gan::GeneratorScratch scratch;
  nn::Mat f;
  std::vector<Answer> answers;
  std::vector<float> pose(45);
  for (int t = 0; t < frames; ++t) {
    for (int j = 0; j < 15; ++j) {
      pose[3 * j] = 0.1f * (j % 5) + 0.02f * t;
      pose[3 * j + 1] = 0.1f * j - 0.5f;
      pose[3 * j + 2] = 2.5f + 0.05f * (j % 3);
    }
    std::vector<Tick> ticks;
    if (!(*s)->AddFrame(t, t / 90.0, pose, nullptr, 0, &ticks, &answers).ok()) return "";
    for (Tick& tick : ticks) {
      (*s)->state()->label = tick.label;
      auto ready = (*s)->model().stepper->Push(tick.frame, (*s)->state(), &scratch, &f);
      if (ready.ok() && *ready) (*s)->OnFollower(f.data(), &answers);
    }
  }
  ipb::SessionSnapshot snap;
  (*s)->Snapshot(&snap);
  return snap.SerializeAsString();
}

void Resume(const uint8_t* data, size_t size) {
  if (size < 1) return;
  const TinyKind kinds[] = {TinyKind::kMetric, TinyKind::kRaw, TinyKind::kAxis};
  const TinyKind kind = kinds[data[0] % 3];
  std::shared_ptr<const LoadedModel> model = mixmatch::fuzz::TinyModel(kind);
  ipb::SessionSnapshot snap;
  if (!snap.ParseFromArray(data + 1, static_cast<int>(size - 1))) return;
  snap.set_model_name(model->name);
  snap.set_model_version(model->version);
  snap.set_checkpoint_sha256(model->checkpoint_sha256);
  auto s = ReactionSession::Restore(model, snap, 0);
  if (!s.ok()) return;
  gan::GeneratorScratch scratch;
  nn::Mat f;
  std::vector<Answer> answers;
  std::vector<float> pose(45, 0.5f);
  const uint64_t next = (*s)->last_seq() + 1;
  for (int i = 0; i < 12; ++i) {
    pose[0] = 0.01f * i;
    std::vector<Tick> ticks;
    if (!(*s)->AddFrame(next + i, 1e3 + i / 90.0, pose, nullptr, 0, &ticks, &answers).ok()) break;
    for (Tick& tick : ticks) {
      (*s)->state()->label = std::move(tick.label);
      auto ready = (*s)->model().stepper->Push(tick.frame, (*s)->state(), &scratch, &f);
      if (!ready.ok()) __builtin_trap();  // Restore let through a state the stepper refuses
      if (*ready) (*s)->OnFollower(f.data(), &answers);
    }
  }
  for (;;) {
    auto more = (*s)->model().stepper->Flush((*s)->state(), &scratch, &f);
    if (!more.ok()) __builtin_trap();
    if (!*more) break;
    (*s)->OnFollower(f.data(), &answers);
  }
  (*s)->Finish(0, &answers);
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  mixmatch::fuzz::QuietProtobufLogs();
  mixmatch::fuzz::MaybeWriteSeeds([](const std::string& dir) {
    bool ok = true;
    const TinyKind kinds[] = {TinyKind::kMetric, TinyKind::kRaw, TinyKind::kAxis};
    for (int k = 0; k < 3; ++k) {
      for (int frames : {1, 17, 40}) {
        const std::string token = TokenAfter(kinds[k], frames);
        ok = ok && !token.empty() &&
             mixmatch::fuzz::WriteSeed(dir,
                                       "token-" + std::to_string(k) + "-" + std::to_string(frames),
                                       std::string(1, static_cast<char>(k)) + token);
      }
    }
    return ok;
  });
  mixmatch::fuzz::TinyModel(TinyKind::kMetric);
  mixmatch::fuzz::TinyModel(TinyKind::kRaw);
  mixmatch::fuzz::TinyModel(TinyKind::kAxis);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Resume(data, size);
  return 0;
}
