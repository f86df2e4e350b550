// host_check: how much of the CPUs the host (or anything else) takes away from this process.
//
//   host_check [--seconds 0.5] [--min-stall-us 20]
//
// One thread per CPU of the process's affinity mask, pinned there, reads CLOCK_MONOTONIC in a
// loop for --seconds. A gap between two reads longer than --min-stall-us is a stall: the
// thread was not running (on a virtual machine, mostly the host running something else on
// that virtual CPU; on any machine, also other tasks and interrupts). Prints one line:
//
//   LOST_PERCENT STALLS_PER_SECOND LONGEST_STALL_US
//
// averaged over the CPUs (the longest stall is the maximum), then one line per CPU on stderr.
// scripts/bench-server.sh runs it before each row, while the server is idle, so that rows
// taken while the host was busy can be told apart. Figures only: the exit status is 0 unless
// the arguments are wrong or a thread cannot be pinned.
#include <pthread.h>
#include <sched.h>
#include <time.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

namespace {

int64_t NowNs() {
  timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec * 1000000000LL + t.tv_nsec;
}

struct Stalls {
  int cpu = 0;
  bool pinned = false;
  int64_t wall_ns = 0, lost_ns = 0, longest_ns = 0, count = 0;
};

void Spin(int64_t duration_ns, int64_t min_stall_ns, Stalls* s) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(s->cpu, &set);
  s->pinned = pthread_setaffinity_np(pthread_self(), sizeof set, &set) == 0;
  if (!s->pinned) return;
  const int64_t start = NowNs();
  int64_t prev = start;
  for (;;) {
    const int64_t now = NowNs();
    const int64_t gap = now - prev;
    if (gap > min_stall_ns) {
      s->lost_ns += gap;
      ++s->count;
      if (gap > s->longest_ns) s->longest_ns = gap;
    }
    prev = now;
    if (now - start >= duration_ns) break;
  }
  s->wall_ns = prev - start;
}

bool ParseDouble(const char* text, double* out) {
  char* end = nullptr;
  *out = std::strtod(text, &end);
  return end != text && *end == '\0';
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 0.5, min_stall_us = 20;
  const char* usage =
      "usage: host_check [--seconds S (at most 60; default 0.5)] [--min-stall-us U (default 20)]\n"
      "prints LOST_PERCENT STALLS_PER_SECOND LONGEST_STALL_US (a spinning thread per CPU)\n";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help") {
      std::fputs(usage, stdout);
      return 0;
    }
    double* target = a == "--seconds" ? &seconds : a == "--min-stall-us" ? &min_stall_us : nullptr;
    if (target == nullptr || i + 1 >= argc || !ParseDouble(argv[++i], target) || *target <= 0 ||
        seconds > 60) {
      std::fputs(usage, stderr);
      return 2;
    }
  }
  cpu_set_t mask;
  if (sched_getaffinity(0, sizeof mask, &mask) != 0) {
    std::perror("host_check: sched_getaffinity");
    return 1;
  }
  std::vector<Stalls> cpus;
  for (int c = 0; c < CPU_SETSIZE; ++c) {
    if (CPU_ISSET(c, &mask)) cpus.push_back(Stalls{c});
  }
  std::vector<std::thread> threads;
  for (Stalls& s : cpus) {
    threads.emplace_back(Spin, static_cast<int64_t>(seconds * 1e9),
                         static_cast<int64_t>(min_stall_us * 1e3), &s);
  }
  for (std::thread& t : threads) t.join();
  double lost = 0, per_second = 0;
  int64_t longest = 0;
  for (const Stalls& s : cpus) {
    if (!s.pinned) {
      std::fprintf(stderr, "host_check: cannot pin a thread to CPU %d\n", s.cpu);
      return 1;
    }
    const double wall = static_cast<double>(s.wall_ns);
    std::fprintf(stderr, "cpu %d: lost %.2f%% in %lld stalls over %g us, longest %.0f us\n", s.cpu,
                 100 * s.lost_ns / wall, static_cast<long long>(s.count), min_stall_us,
                 s.longest_ns / 1e3);
    lost += 100 * s.lost_ns / wall / cpus.size();
    per_second += s.count / (wall * 1e-9) / cpus.size();
    if (s.longest_ns > longest) longest = s.longest_ns;
  }
  std::printf("%.2f %.0f %.0f\n", lost, per_second, longest / 1e3);
  return 0;
}
