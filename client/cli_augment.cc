// `mixmatch augment ...`: the Augmentation job commands (see kAugmentUsage).
#include <filesystem>
#include <fstream>
#include <random>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/cli_internal.h"
#include "google/protobuf/util/json_util.h"
#include "model/data/motion_io.h"
#include "model/util/file.h"
#include "model/util/json.h"

namespace mixmatch::client::cli {

const char kAugmentUsage[] =
    "usage: mixmatch [global flags] augment COMMAND ...\n"
    "  submit --model M [--version V] (--per-class N | (--label L | --label-vector V) [--count "
    "K])\n"
    "         [--upload FILE[,FILE...] | --sbu-path DIR [--split loso|pair] [--fold K]\n"
    "          [--part all|train|validation|test]] [--any-class]\n"
    "         [--label-jitter X] [--mirror P] [--time-warp W] [--noise METRES] [--seed S]\n"
    "         [--format sbu|json|glb] [--request-id ID] [--watch] [--follower-start X,Y,Z]\n"
    "      queues a GenerateAugmentedSet job and prints its id. Leaders come from the SBU data\n"
    "      set on the server (default) or from local motion files (--upload, resampled to the\n"
    "      model's rate; a model that faces the follower gets each file's follower start as\n"
    "      `mixmatch --help` says, --follower-start X,Y,Z for all). The request id (default: a\n"
    "      random one) makes retries idempotent.\n"
    "      --watch: then watch it as `augment watch` does.\n"
    "  status [JOB] [--state queued|running|succeeded|failed|cancelled] [--limit K]\n"
    "      one job, or the newest jobs\n"
    "  watch JOB [--deadline D]       a progress bar until the job finishes; exit 0 when it\n"
    "                                 SUCCEEDED, 8 when it FAILED or was CANCELLED\n"
    "  cancel JOB                     cancels a queued or running job\n"
    "  fetch JOB --out DIR [--offset K] [--deadline D]\n"
    "      writes every sample of a succeeded job to DIR (the server's file names) and\n"
    "      DIR/manifest.jsonl (one line per sample), with a progress bar; --offset resumes\n"
    "--json: the Job (or list, or fetch summary) as JSON on stdout, no progress bar.\n";

namespace {

std::string JobJson(const google::protobuf::Message& m) {
  google::protobuf::util::JsonPrintOptions o;
  o.preserve_proto_field_names = true;
  std::string s;
  (void)google::protobuf::util::MessageToJsonString(m, &s, o);
  return s;
}

std::string StateName(pb::JobState s) {
  std::string n = pb::JobState_Name(s);
  if (n.rfind("JOB_STATE_", 0) == 0) n = n.substr(10);
  return absl::AsciiStrToLower(n);
}

bool Finished(pb::JobState s) {
  return s == pb::JOB_STATE_SUCCEEDED || s == pb::JOB_STATE_FAILED || s == pb::JOB_STATE_CANCELLED;
}

std::string JobLine(const pb::Job& j) {
  // WatchJob messages may leave the spec out: then only the version is known.
  const std::string model = j.spec().model().name().empty()
                                ? "version " + j.model_version()
                                : j.spec().model().name() + "/" + j.model_version();
  std::string line = absl::StrFormat("%s  %s  %d/%d sequences  model %s  attempts %d", j.id(),
                                     StateName(j.state()), j.done_sequences(), j.total_sequences(),
                                     model, j.attempts());
  if (j.cancel_requested() && !Finished(j.state())) line += "  (cancel requested)";
  if (!j.error().empty()) absl::StrAppend(&line, "  error: ", j.error());
  return line;
}

int JobExit(const pb::Job& j) { return j.state() == pb::JOB_STATE_SUCCEEDED ? kExitOk : kExitJob; }

bool ParseFloatFlag(const Invocation& inv, const char* name, float lo, float hi, float* out,
                    int* code) {
  if (!inv.has(name)) return true;
  if (!absl::SimpleAtof(inv.get(name), out) || !(*out >= lo && *out <= hi)) {
    *code = Usage(inv, absl::StrFormat("--%s must be a number in [%g, %g]", name, lo, hi));
    return false;
  }
  return true;
}

int Watch(Invocation& inv, const std::string& id) {
  absl::Duration deadline = absl::Hours(24);
  if (inv.has("deadline") && !ParseSeconds(inv.get("deadline"), &deadline)) {
    return Usage(inv, "--deadline must be a duration");
  }
  const bool bar = !inv.json;
  auto last = inv.client->WatchJob(
      id,
      [&](const pb::Job& j) {
        if (bar) {
          *inv.err << "\r"
                   << ProgressBar(j.done_sequences(), j.total_sequences(), StateName(j.state()))
                   << std::flush;
        }
      },
      deadline);
  if (bar) *inv.err << "\n";
  if (!last.ok()) return Fail(inv, last.status());
  if (inv.json) {
    *inv.out << JobJson(*last) << "\n";
  } else {
    *inv.out << JobLine(*last) << "\n";
  }
  return JobExit(*last);
}

int Submit(Invocation& inv) {
  if (inv.get("model").empty()) return Usage(inv, "augment submit needs --model");
  int code = 0;
  pb::GenerateAugmentedSetRequest req;
  pb::AugmentationSpec* spec = req.mutable_spec();
  spec->mutable_model()->set_name(inv.get("model"));
  spec->mutable_model()->set_version(inv.get("version"));
  auto m = inv.client->Describe(inv.get("model"), inv.get("version"));
  if (!m.ok()) return Fail(inv, m.status());
  // Labels.
  const bool per_class = inv.has("per-class");
  const bool one = inv.has("label") || inv.has("label-vector");
  if (per_class == one) {
    return Usage(inv, "augment submit needs --per-class N or one --label / --label-vector");
  }
  if (per_class) {
    int n;
    if (!absl::SimpleAtoi(inv.get("per-class"), &n) || n < 1) {
      return Usage(inv, "--per-class must be a positive integer");
    }
    spec->set_sequences_per_class(n);
  } else {
    if (inv.has("label") && inv.has("label-vector")) {
      return Usage(inv, "give one of --label and --label-vector");
    }
    std::vector<std::string> classes(m->class_names().begin(), m->class_names().end());
    auto label = inv.has("label") ? ResolveLabel(inv.get("label"), classes)
                                  : LabelFromVector(inv.get("label-vector"), m->class_names_size());
    if (!label.ok()) return Usage(inv, std::string(label.status().message()));
    int count = 1;
    if (inv.has("count") && (!absl::SimpleAtoi(inv.get("count"), &count) || count < 1)) {
      return Usage(inv, "--count must be a positive integer");
    }
    pb::LabelCount* lc = spec->add_labels();
    *lc->mutable_label() = *label;
    lc->set_count(count);
  }
  // Leaders.
  if (inv.has("upload")) {
    if (inv.has("sbu-path") || inv.has("split") || inv.has("fold") || inv.has("part")) {
      return Usage(
          inv,
          "--upload and the SBU flags (--sbu-path, --split, --fold, --part) exclude each other");
    }
    pb::UploadedLeaders* up = spec->mutable_uploaded();
    up->set_any_class(inv.has("any-class"));
    std::vector<std::string> joints(m->skeleton().joint_names().begin(),
                                    m->skeleton().joint_names().end());
    const double native = m->native_fps() > 0 ? m->native_fps() : 15;
    const std::vector<std::string> paths =
        absl::StrSplit(inv.get("upload"), ',', absl::SkipEmpty());
    for (const std::string& path : paths) {
      int code = 0;
      MotionClip read;
      if (!ReadInput(inv, path, &read, &code)) return code;
      const MotionClip* clip = &read;
      auto leader = MatchJoints(clip->leader, clip->joint_names, joints, path, inv.map());
      if (!leader.ok()) {
        *inv.err << "error: " << leader.status().message() << "\n";
        return kExitFile;
      }
      const double from = clip->fps > 0 ? clip->fps : native;
      if (!ResampledFits(inv, leader->rows(), from, native, &code)) return code;
      const Frames f = ResampleFrames(*leader, from, native);
      pb::LeaderMotion* lm = up->add_motions();
      lm->set_name(std::filesystem::path(path).filename().string());
      std::optional<pb::Point> start;
      std::string how;
      if (!FollowerStartFor(inv, *m, *clip, path, *leader, &start, &how, &code)) return code;
      if (start) *lm->mutable_follower_start() = *start;
      for (Eigen::Index t = 0; t < f.rows(); ++t) {
        lm->add_frames()->mutable_positions()->Add(f.row(t).data(), f.row(t).data() + f.cols());
      }
    }
    if (up->motions_size() == 0) return Usage(inv, "--upload needs at least one file");
  } else {
    pb::SbuSource* sbu = spec->mutable_sbu();
    sbu->set_path(inv.get("sbu-path"));
    const std::string split = inv.get("split", "loso");
    if (split == "loso") {
      sbu->set_split(pb::SPLIT_KIND_LOSO);
    } else if (split == "pair") {
      sbu->set_split(pb::SPLIT_KIND_PAIR_FOLD);
    } else {
      return Usage(inv, "--split must be loso or pair");
    }
    int fold = 0;
    if (inv.has("fold") && (!absl::SimpleAtoi(inv.get("fold"), &fold) || fold < 0)) {
      return Usage(inv, "--fold must be a non-negative integer");
    }
    sbu->set_fold(fold);
    const std::string part = inv.get("part", "all");
    if (part == "all") {
      sbu->set_part(pb::SPLIT_PART_ALL);
    } else if (part == "train") {
      sbu->set_part(pb::SPLIT_PART_TRAIN);
    } else if (part == "validation") {
      sbu->set_part(pb::SPLIT_PART_VALIDATION);
    } else if (part == "test") {
      sbu->set_part(pb::SPLIT_PART_TEST);
    } else {
      return Usage(inv, "--part must be all, train, validation or test");
    }
    sbu->set_any_class(inv.has("any-class"));
  }
  pb::Perturbations* p = spec->mutable_perturbations();
  float v = 0;
  if (!ParseFloatFlag(inv, "label-jitter", 0, 1, &v, &code)) return code;
  p->set_label_scale_jitter(v);
  v = 0;
  if (!ParseFloatFlag(inv, "mirror", 0, 1, &v, &code)) return code;
  p->set_mirror_probability(v);
  v = 0;
  if (!ParseFloatFlag(inv, "time-warp", 0, 0.5f, &v, &code)) return code;
  p->set_time_warp(v);
  v = 0;
  if (!ParseFloatFlag(inv, "noise", 0, 0.1f, &v, &code)) return code;
  p->set_joint_noise_metres(v);
  uint64_t seed = 0;
  if (inv.has("seed") && !absl::SimpleAtoi(inv.get("seed"), &seed)) {
    return Usage(inv, "--seed must be a non-negative integer");
  }
  spec->set_seed(seed);
  const std::string format = inv.get("format", "sbu");
  if (format == "sbu") {
    spec->set_format(pb::OUTPUT_FORMAT_SBU_TEXT);
  } else if (format == "json") {
    spec->set_format(pb::OUTPUT_FORMAT_JSON);
  } else if (format == "glb") {
    spec->set_format(pb::OUTPUT_FORMAT_GLB);
  } else {
    return Usage(inv, "--format must be sbu, json or glb");
  }
  std::string request_id = inv.get("request-id");
  if (request_id.empty()) {
    std::random_device rd;
    request_id = absl::StrFormat("mixmatch-%08x%08x", rd(), rd());
  }
  req.set_request_id(request_id);
  auto resp = inv.client->Submit(req);
  if (!resp.ok()) return Fail(inv, resp.status());
  if (inv.has("watch")) {
    if (!inv.json) {
      *inv.out << resp->job().id() << (resp->created() ? " queued" : " (existing job)") << "\n";
    }
    return Watch(inv, resp->job().id());
  }
  if (inv.json) {
    *inv.out << JobJson(*resp) << "\n";
  } else {
    *inv.out << resp->job().id() << (resp->created() ? " queued" : " (existing job)") << ": "
             << resp->job().total_sequences() << " sequences, request id " << request_id << "\n";
  }
  return kExitOk;
}

int Status(Invocation& inv) {
  if (inv.words.size() > 2) return Usage(inv, "augment status takes at most one JOB");
  if (inv.words.size() == 2) {
    auto j = inv.client->GetJob(inv.words[1]);
    if (!j.ok()) return Fail(inv, j.status());
    *inv.out << (inv.json ? JobJson(*j) : JobLine(*j)) << "\n";
    return kExitOk;
  }
  pb::ListJobsRequest req;
  if (inv.has("state")) {
    pb::JobState s;
    if (!pb::JobState_Parse("JOB_STATE_" + absl::AsciiStrToUpper(inv.get("state")), &s) ||
        s == pb::JOB_STATE_UNSPECIFIED) {
      return Usage(inv, "--state must be queued, running, succeeded, failed or cancelled");
    }
    req.set_state(s);
  }
  int limit = 0;
  if (inv.has("limit") && (!absl::SimpleAtoi(inv.get("limit"), &limit) || limit < 1)) {
    return Usage(inv, "--limit must be a positive integer");
  }
  req.set_limit(limit);
  auto list = inv.client->ListJobs(req);
  if (!list.ok()) return Fail(inv, list.status());
  if (inv.json) {
    *inv.out << JobJson(*list) << "\n";
  } else {
    for (const pb::Job& j : list->jobs()) *inv.out << JobLine(j) << "\n";
  }
  return kExitOk;
}

// A server-chosen file name must stay inside the output folder.
bool SafeFileName(const std::string& name) {
  return !name.empty() && name.find('/') == std::string::npos &&
         name.find('\\') == std::string::npos && name[0] != '.' && name.size() <= 255;
}

int Fetch(Invocation& inv, const std::string& id) {
  const std::string dir = inv.get("out");
  if (dir.empty()) return Usage(inv, "augment fetch needs --out DIR");
  int64_t offset = 0;
  if (inv.has("offset") && (!absl::SimpleAtoi(inv.get("offset"), &offset) || offset < 0)) {
    return Usage(inv, "--offset must be a non-negative integer");
  }
  absl::Duration deadline = absl::Hours(1);
  if (inv.has("deadline") && !ParseSeconds(inv.get("deadline"), &deadline)) {
    return Usage(inv, "--deadline must be a duration");
  }
  auto job = inv.client->GetJob(id);
  if (!job.ok()) return Fail(inv, job.status());
  if (job->state() != pb::JOB_STATE_SUCCEEDED) {
    *inv.err << "error: job " << id << " is " << StateName(job->state())
             << "; only a succeeded job has results\n";
    return Finished(job->state()) ? kExitJob : kExitRejected;
  }
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    *inv.err << "error: " << dir << ": " << ec.message() << "\n";
    return kExitFile;
  }
  const std::string manifest_path = dir + "/manifest.jsonl";
  std::ofstream manifest(manifest_path, offset > 0 ? std::ios::app : std::ios::trunc);
  if (!manifest) {
    *inv.err << "error: " << manifest_path << ": cannot open for writing\n";
    return kExitFile;
  }
  const int64_t total = job->total_sequences();
  int64_t written = 0, bytes = 0;
  const bool bar = !inv.json;
  bool local_error = false;  // a failure on this side (file name, disk), not the server's
  absl::Status s = inv.client->ReadResults(
      id, offset,
      [&](const pb::AugmentedSample& sample) -> absl::Status {
        if (!SafeFileName(sample.file_name())) {
          local_error = true;
          return absl::InternalError(absl::StrCat(
              "sample ", sample.index(), ": unsafe file name \"", sample.file_name(), "\""));
        }
        const std::string path = dir + "/" + sample.file_name();
        if (absl::Status w = WriteFileAtomic(path, sample.data()); !w.ok()) {
          local_error = true;
          return w;
        }
        Json line = Json::Object();
        line.set("index", static_cast<int64_t>(sample.index()));
        line.set("file", sample.file_name());
        line.set("source", sample.source());
        line.set("class_index", sample.class_index());
        line.set("class_name", sample.class_name());
        Json label = Json::Array();
        for (float x : sample.label()) label.push_back(static_cast<double>(x));
        line.set("label", std::move(label));
        line.set("mirrored", sample.mirrored());
        line.set("time_scale", static_cast<double>(sample.time_scale()));
        line.set("frames", sample.frames());
        manifest << line.Dump() << "\n";
        manifest.flush();
        if (!manifest) {
          local_error = true;
          return absl::InternalError(manifest_path + ": write failed");
        }
        ++written;
        bytes += static_cast<int64_t>(sample.data().size());
        if (bar) {
          *inv.err << "\r" << ProgressBar(sample.index() + 1, total, sample.file_name())
                   << std::flush;
        }
        return absl::OkStatus();
      },
      deadline);
  if (bar) *inv.err << "\n";
  if (!s.ok()) {
    *inv.err << (local_error ? "error: " + std::string(s.message()) + "\n" : "") << "(fetched "
             << written << " samples; resume with --offset " << offset + written << ")\n";
    return local_error ? kExitFile : Fail(inv, s);
  }
  if (inv.json) {
    Json j = Json::Object();
    j.set("job", id);
    j.set("samples", written);
    j.set("bytes", bytes);
    j.set("out", dir);
    j.set("manifest", manifest_path);
    *inv.out << j.Dump() << "\n";
  } else {
    *inv.out << absl::StrFormat("wrote %d samples (%d bytes) and manifest.jsonl to %s\n", written,
                                bytes, dir);
  }
  return kExitOk;
}

}  // namespace

int RunAugment(Invocation& inv) {
  if (inv.words.empty()) {
    *inv.err << kAugmentUsage;
    return kExitUsage;
  }
  const std::string& sub = inv.words[0];
  if (sub == "submit") {
    if (inv.words.size() != 1) return Usage(inv, "augment submit takes no JOB argument");
    return Submit(inv);
  }
  if (sub == "status") return Status(inv);
  if (sub == "watch" || sub == "cancel" || sub == "fetch") {
    if (inv.words.size() != 2) return Usage(inv, "augment " + sub + " needs one JOB id");
    const std::string& id = inv.words[1];
    if (sub == "watch") return Watch(inv, id);
    if (sub == "fetch") return Fetch(inv, id);
    auto j = inv.client->CancelJob(id);
    if (!j.ok()) return Fail(inv, j.status());
    *inv.out << (inv.json ? JobJson(*j) : JobLine(*j)) << "\n";
    return kExitOk;
  }
  return Usage(inv,
               "unknown augment command \"" + sub + "\" (submit, status, watch, cancel, fetch)");
}

}  // namespace mixmatch::client::cli
