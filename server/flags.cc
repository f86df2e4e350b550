#include "server/flags.h"

#include <functional>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/time.h"
#include "model/util/command_line.h"

namespace mixmatch::server {
namespace {

struct Flag {
  const char* name;
  const char* help;
  std::function<std::string(const ServerFlags&)> get;         // the value as text
  std::function<bool(const std::string&, ServerFlags*)> set;  // false: malformed
};

bool SetInt(const std::string& v, int* out, int lo) {
  int x;
  if (!absl::SimpleAtoi(v, &x) || x < lo) return false;
  *out = x;
  return true;
}

bool SetDuration(const std::string& v, absl::Duration* out) {
  absl::Duration d;
  if (!absl::ParseDuration(v, &d) || d < absl::ZeroDuration()) return false;
  *out = d;
  return true;
}

#define MM_INT(flag, field, lo, text)                                                         \
  Flag {                                                                                      \
    flag, text, [](const ServerFlags& f) { return absl::StrCat(f.options.field); },           \
        [](const std::string& v, ServerFlags* f) { return SetInt(v, &f->options.field, lo); } \
  }
#define MM_DUR(flag, field, text)                                                              \
  Flag {                                                                                       \
    flag, text, [](const ServerFlags& f) { return absl::FormatDuration(f.options.field); },    \
        [](const std::string& v, ServerFlags* f) { return SetDuration(v, &f->options.field); } \
  }
#define MM_STR(flag, field, text)                                     \
  Flag {                                                              \
    flag, text, [](const ServerFlags& f) { return f.options.field; }, \
        [](const std::string& v, ServerFlags* f) {                    \
          f->options.field = v;                                       \
          return !v.empty();                                          \
        }                                                             \
  }

// A bool option spelled as one of two words: `off` (false) or `on` (true).
#define MM_CHOICE(flag, field, off, on, text)                                                 \
  Flag {                                                                                      \
    flag, text, [](const ServerFlags& f) { return std::string(f.options.field ? on : off); }, \
        [](const std::string& v, ServerFlags* f) {                                            \
          if (v != off && v != on) return false;                                              \
          f->options.field = v == on;                                                         \
          return true;                                                                        \
        }                                                                                     \
  }

// A text option that may be empty (paths whose absence means "off").
#define MM_PATH(flag, field, text)                                    \
  Flag {                                                              \
    flag, text, [](const ServerFlags& f) { return f.options.field; }, \
        [](const std::string& v, ServerFlags* f) {                    \
          f->options.field = v;                                       \
          return true;                                                \
        }                                                             \
  }

const std::vector<Flag>& Flags() {
  static const std::vector<Flag> kFlags = {
      MM_STR("host", listen.host,
             "address to listen on (default loopback; another needs tokens or TLS, or "
             "--insecure yes)"),
      MM_INT("port", listen.port, 0, "gRPC port; 0 picks a free port (logged)"),
      MM_STR("models", models_dir, "models directory, laid out <name>/<version>/"),
      MM_INT("metrics-port", listen.metrics_port, -1,
             "Prometheus /metrics port; 0 picks a free port, -1 disables"),
      MM_STR("metrics-host", listen.metrics_host,
             "address of the metrics endpoint (default loopback)"),
      MM_CHOICE("insecure", security.allow_insecure, "no", "yes",
                "yes: serve a non-loopback --host or --web-host without tokens or TLS"),
      MM_INT("web-port", listen.web_port, -1,
             "live page (label sliders in a browser; server/README.md); 0 picks a free port, "
             "-1 (default) off"),
      MM_STR("web-host", listen.web_host, "address of the live page (default loopback only)"),
      MM_PATH("unix-socket", listen.unix_socket,
              "also listen on this Unix-domain socket (clients use --server unix:PATH); empty: no"),
      MM_INT("step-threads", batching.step_threads, 1, "worker threads of the step batcher"),
      MM_INT("max-batch", batching.max_batch, 1, "most sessions in one batched model step"),
      MM_DUR("max-batch-wait", batching.max_batch_wait,
             "longest wait for a batch to fill after its first session (e.g. 500us; "
             "server/README.md, Performance)"),
      MM_CHOICE("step-priority", batching.step_realtime, "normal", "realtime",
                "normal, or realtime: the step workers run under SCHED_FIFO (needs CAP_SYS_NICE; "
                "see server/README.md)"),
      MM_INT("work-threads", generate.work_threads, 1, "threads for Generate and model reloads"),
      MM_INT("callback-threads", listen.callback_threads, 0,
             "gRPC callback threads serving RPCs, the others parked (1: a third less CPU per "
             "frame, worse tails near capacity; server/README.md); 0: all gRPC starts"),
      MM_INT("max-sessions", streams.max_sessions, 1,
             "concurrent streams (RESOURCE_EXHAUSTED beyond)"),
      MM_INT("max-message-bytes", listen.max_message_bytes, 1024,
             "largest request or response message (RESOURCE_EXHAUSTED beyond)"),
      MM_INT("max-generate-frames", generate.max_generate_frames, 1, "most frames in one Generate"),
      MM_INT("max-generate-queue", generate.max_generate_queue, 1,
             "Generate calls waiting for a work thread (RESOURCE_EXHAUSTED beyond)"),
      MM_INT("stream-queue", streams.stream_queue, 1,
             "answers queued per stream for a slow reader; then the oldest is dropped"),
      MM_INT("max-pending-ticks", streams.max_pending_ticks, 1,
             "model steps queued per stream before the server stops reading it"),
      MM_DUR("idle-timeout", streams.idle_timeout,
             "a stream without frames for this long ends with DEADLINE_EXCEEDED"),
      MM_INT("label-blend-frames", streams.label_blend_frames, 0,
             "model frames over which a label change is blended"),
      MM_CHOICE("tick-phase", streams.spread_tick_phase, "first-frame", "spread",
                "first-frame: a session's model steps start at its first frame (streams equal "
                "offline inference), or spread: each session's start is offset by a part of the "
                "model period, spreading the steps of clients that send in lockstep "
                "(server/README.md)"),
      Flag{"max-coordinate", "largest |coordinate| accepted, in metres",
           [](const ServerFlags& f) { return absl::StrCat(f.options.max_coordinate); },
           [](const std::string& v, ServerFlags* f) {
             float x;
             if (!absl::SimpleAtof(v, &x) || !(x > 0)) return false;
             f->options.max_coordinate = x;
             return true;
           }},
      Flag{"forecast-gain",
           "RESAMPLE_FORECAST: the share of the last model step a forecast adds, in [0, 1] (0: "
           "the model's own path one model period late, smoothest; 1: a constant-velocity "
           "forecast, least lag; server/README.md)",
           [](const ServerFlags& f) { return absl::StrCat(f.options.streams.forecast_gain); },
           [](const std::string& v, ServerFlags* f) {
             double x;
             if (!absl::SimpleAtod(v, &x) || !(x >= 0 && x <= 1)) return false;
             f->options.streams.forecast_gain = x;
             return true;
           }},
      MM_DUR("drain-timeout", streams.drain_timeout,
             "on SIGTERM, how long running streams may finish before shutdown"),
      MM_PATH("tls-cert", security.tls_cert_file,
              "TLS certificate chain (PEM); with --tls-key enables TLS"),
      MM_PATH("tls-key", security.tls_key_file, "TLS private key (PEM)"),
      MM_PATH("tokens-file", security.tokens_file,
              "bearer tokens file (\"TOKEN [admin]\" per line, re-read on reload); empty: no auth"),
      MM_PATH("jobs-db", jobs.db_path,
              "augmentation job queue: an SQLite file (created if absent; one server) or a "
              "postgresql:// URL (servers sharing it share the queue); empty: no jobs"),
      MM_INT("job-workers", jobs.workers, 0,
             "augmentation job worker threads (niced, separate from streaming)"),
      MM_DUR("job-retention", jobs.retention,
             "finished jobs and their results are removed this long after they finish"),
      MM_DUR("job-lease", jobs.lease,
             "lease of a running job, renewed every third; a dead server's job resumes after it"),
      MM_INT("job-max-attempts", jobs.max_attempts, 1,
             "starts of a job (lost workers included) before it fails"),
      MM_INT("job-max-sequences", jobs.max_sequences, 1,
             "most sequences in one job (RESOURCE_EXHAUSTED beyond)"),
      MM_INT("job-nice", jobs.nice, 0, "niceness added to the job worker threads (0..19)"),
      MM_DUR("job-batch-delay", jobs.batch_delay,
             "pause after each batch of 16 sequences of a job (throttling)"),
      MM_PATH("sbu-dir", jobs.sbu_dir,
              "SBU data set for jobs with an empty sbu.path; empty: $MIXMATCH_SBU_DIR, else "
              "../shared/data/sbu"),
      Flag{"log-level", "trace, debug, info, warn, error or off",
           [](const ServerFlags& f) { return f.log_level; },
           [](const std::string& v, ServerFlags* f) {
             for (const char* l : {"trace", "debug", "info", "warn", "error", "off"}) {
               if (v == l) {
                 f->log_level = v;
                 return true;
               }
             }
             return false;
           }},
  };
  return kFlags;
}

#undef MM_INT
#undef MM_DUR
#undef MM_STR

}  // namespace

absl::StatusOr<ServerFlags> ParseServerFlags(const std::vector<std::string>& args) {
  // The grammar all mixmatch programs share (model/util/command_line.h); every flag of the table
  // takes a value (booleans are spelled as two words).
  FlagSpec spec;
  spec.switches = {"help"};
  for (const Flag& fl : Flags()) spec.values.insert(fl.name);
  auto parsed = ParsedArgs::Parse(args, spec);
  if (!parsed.ok()) return parsed.status();
  if (!parsed->positional().empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("unexpected argument \"", parsed->positional()[0], "\""));
  }
  ServerFlags f;
  for (const auto& [name, value] : parsed->in_order()) {
    if (name == "help") {
      f.help = true;
      continue;
    }
    const Flag* flag = nullptr;
    for (const Flag& fl : Flags()) {
      if (name == fl.name) flag = &fl;
    }
    if (!flag->set(value, &f)) {
      return absl::InvalidArgumentError(
          absl::StrCat("--", name, ": bad value \"", value, "\" (", flag->help, ")"));
    }
  }
  return f;
}

std::string ServerFlagsHelp() {
  std::string s =
      "usage: mixmatch-server [--flag=value ...]\n"
      "Serves mixmatch reaction models over gRPC (mixmatch.v1.Reaction, mixmatch.v1.Admin,\n"
      "mixmatch.v1.Augmentation, grpc.health.v1.Health, reflection). SIGHUP reloads the\n"
      "models; SIGTERM drains.\n\n"
      "flags:\n";
  const ServerFlags defaults;
  for (const Flag& f : Flags()) {
    const std::string def = f.get(defaults);
    absl::StrAppendFormat(&s, "  --%-20s %s (default: %s)\n", f.name, f.help,
                          def.empty() ? "\"\"" : def);
  }
  return s;
}

}  // namespace mixmatch::server
