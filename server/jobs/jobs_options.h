// Options of the augmentation jobs subsystem (the --jobs-db, --job-* flags of mixmatch-server).
// A plain struct so that server.h can hold it without the subsystem's headers.
#ifndef MIXMATCH_SERVER_JOBS_JOBS_OPTIONS_H_
#define MIXMATCH_SERVER_JOBS_JOBS_OPTIONS_H_

#include <cstdint>
#include <functional>
#include <string>

#include "absl/time/time.h"

namespace mixmatch::server::jobs {

struct JobsOptions {
  // The job queue: an SQLite file (created when absent; one server) or a postgresql:// URL
  // (any number of servers share the queue). Default empty: no jobs; the Augmentation service
  // answers UNAVAILABLE.
  std::string db_path;
  int workers = 1;                                 // default 1 batch worker thread
  absl::Duration retention = absl::Hours(24 * 7);  // default 7 days: finished jobs, then removed
  absl::Duration lease = absl::Seconds(15);        // default 15 s lease, heartbeat every 5 s
  int max_attempts = 3;                            // default 3 starts before FAILED
  int max_sequences = 10000;                       // default 10000 samples per job
  int nice = 10;                                   // default +10 niceness of the workers
  // SBU root for specs with an empty sbu.path. Default empty: $MIXMATCH_SBU_DIR, else
  // ../shared/data/sbu.
  std::string sbu_dir;
  absl::Duration purge_every = absl::Minutes(1);  // default: retention sweep each minute
  absl::Duration poll = absl::Milliseconds(500);  // default: workers look for jobs each 0.5 s
  // A pause after each stored batch: throttles batch work (and lets tests kill a server in
  // the middle of a job). Default 0.
  absl::Duration batch_delay = absl::ZeroDuration();
  // Test seams: the wall clock (Unix ms) of the store; a hook after each stored batch.
  std::function<int64_t()> now_ms;
  std::function<void(int64_t first, int64_t count)> after_batch;
};

}  // namespace mixmatch::server::jobs

#endif  // MIXMATCH_SERVER_JOBS_JOBS_OPTIONS_H_
