// A streaming session fed arbitrary messages: the input is up to 64 length-prefixed
// mixmatch.v1.StreamRequest messages (fuzz_util.h SplitMessages) pushed in order into one
// stream, as the StreamReaction reactor does: the config (server/requests.h SessionFromConfig,
// the server's own code, on a tiny model named "metric", "raw" or "offline"), then frames (label,
// AddFrame), each tick stepped at once like the batcher (GeneratorStepper::Push), and at the end
// Flush and Finish. The first error ends the stream, as it does the RPC; so does a message that
// does not parse.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "fuzz/fuzz_util.h"
#include "mixmatch/v1/reaction.pb.h"
#include "server/convention_proto.h"
#include "server/coordinates.h"
#include "server/requests.h"
#include "server/session.h"

namespace {

namespace pb = ::mixmatch::v1;
using namespace mixmatch::server;  // NOLINT: the fuzz target mirrors server.cc
namespace nn = mixmatch::nn;
namespace gan = mixmatch::gan;

constexpr size_t kMaxMessages = 64;

absl::StatusOr<std::unique_ptr<ReactionSession>> Configure(const pb::SessionConfig& c) {
  using mixmatch::fuzz::TinyKind;
  std::shared_ptr<const LoadedModel> model;
  if (c.model().name() == "metric") {
    model = mixmatch::fuzz::TinyModel(TinyKind::kMetric);
  } else if (c.model().name() == "raw") {
    model = mixmatch::fuzz::TinyModel(TinyKind::kRaw);
  } else if (c.model().name() == "offline") {
    model = mixmatch::fuzz::TinyModel(TinyKind::kOffline);
  } else if (c.model().name() == "axis") {
    model = mixmatch::fuzz::TinyModel(TinyKind::kAxis);
  } else {
    return absl::NotFoundError("config.model");
  }
  mixmatch::server::SessionDefaults defaults;
  // --tick-phase spread: the client id's length stands in for the session number.
  defaults.tick_phase = SpreadTickPhase(c.client_id().size());
  return mixmatch::server::SessionFromConfig(c, std::move(model), defaults);
}

// Runs one stream; returns at its first error.
void Stream(const std::vector<absl::string_view>& messages) {
  std::unique_ptr<ReactionSession> session;
  gan::GeneratorScratch scratch;
  nn::Mat follower;
  std::vector<Answer> answers;
  for (absl::string_view bytes : messages) {
    pb::StreamRequest req;
    if (!req.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) break;
    if (req.has_config()) {
      if (session != nullptr) break;  // config sent twice
      auto s = Configure(req.config());
      if (!s.ok()) return;
      session = *std::move(s);
      continue;
    }
    if (!req.has_frame() || session == nullptr) return;
    const pb::LeaderFrame& f = req.frame();
    nn::Mat label;
    if (f.has_label()) {
      auto l = LabelFromProto(f.label(), session->model(), "frame.label");
      if (!l.ok()) return;
      label = *std::move(l);
    }
    std::vector<Tick> ticks;
    const auto& pos = f.pose().positions();
    if (!session
             ->AddFrame(f.seq(), f.timestamp(), absl::MakeConstSpan(pos.data(), pos.size()),
                        f.has_label() ? &label : nullptr, 0, &ticks, &answers)
             .ok()) {
      return;
    }
    for (Tick& t : ticks) {
      session->state()->label = std::move(t.label);
      auto ready = session->model().stepper->Push(t.frame, session->state(), &scratch, &follower);
      if (!ready.ok()) __builtin_trap();  // an accepted frame must step
      if (*ready) session->OnFollower(follower.data(), &answers);
    }
  }
  if (session == nullptr) return;
  for (;;) {
    auto more = session->model().stepper->Flush(session->state(), &scratch, &follower);
    if (!more.ok()) __builtin_trap();
    if (!*more) break;
    session->OnFollower(follower.data(), &answers);
  }
  session->Finish(0, &answers);
  if (static_cast<int64_t>(answers.size()) != session->frames_in()) __builtin_trap();
}

bool WriteStreamSeeds(const std::string& dir) {
  bool ok = true;
  // A client at 90 fps (resampled), one at the model's 15 fps (direct) and one sending
  // timestamps, in centimetres Z up with a rig; each with a label change; and one to the model
  // facing the follower, with its start position.
  for (int variant = 0; variant < 4; ++variant) {
    std::vector<std::string> msgs;
    pb::StreamRequest cfg;
    pb::SessionConfig* c = cfg.mutable_config();
    c->mutable_model()->set_name(variant == 1 ? "raw" : variant == 3 ? "axis" : "metric");
    if (variant == 3) {
      c->mutable_follower_start()->set_x(0.5f);
      c->mutable_follower_start()->set_z(1.5f);
    }
    c->mutable_label()->add_class_names("pushing");
    c->set_fps(variant == 0 ? 90 : variant == 1 ? 15 : 0);
    c->set_resample(variant == 2 ? pb::RESAMPLE_INTERPOLATE : pb::RESAMPLE_DEFAULT);
    const float unit = variant == 2 ? 100.f : 1.f;
    if (variant == 2) {
      c->mutable_convention()->set_units(pb::LENGTH_UNIT_CENTIMETRES);
      c->mutable_convention()->set_up(pb::UP_AXIS_Z);
      for (int j = 0; j < 15; ++j) c->mutable_rig()->add_bone_lengths(j == 2 ? 0.f : 30.f);
    }
    msgs.push_back(cfg.SerializeAsString());
    for (int t = 0; t < 8; ++t) {
      pb::StreamRequest fr;
      pb::LeaderFrame* f = fr.mutable_frame();
      f->set_seq(t + 1);
      f->set_timestamp(t / 30.0);
      for (int j = 0; j < 15; ++j) {
        const float x = 0.1f * (j % 5) + 0.02f * t, y = 0.1f * j - 0.5f, z = 2.5f + 0.05f * (j % 3);
        f->mutable_pose()->add_positions(unit * x);
        f->mutable_pose()->add_positions(unit * (variant == 2 ? -z : y));
        f->mutable_pose()->add_positions(unit * (variant == 2 ? y : z));
      }
      if (t == 4) f->mutable_label()->add_class_names("hugging=0.5");
      msgs.push_back(fr.SerializeAsString());
    }
    ok = ok && mixmatch::fuzz::WriteSeed(dir, absl::StrCat("stream-", variant),
                                         mixmatch::fuzz::JoinMessages(msgs));
  }
  return ok;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  mixmatch::fuzz::QuietProtobufLogs();
  mixmatch::fuzz::MaybeWriteSeeds(WriteStreamSeeds);
  using mixmatch::fuzz::TinyKind;
  for (TinyKind k : {TinyKind::kMetric, TinyKind::kRaw, TinyKind::kOffline, TinyKind::kAxis}) {
    mixmatch::fuzz::TinyModel(k);
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Stream(mixmatch::fuzz::SplitMessages(data, size, kMaxMessages));
  return 0;
}
