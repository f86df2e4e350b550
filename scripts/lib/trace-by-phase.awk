# Groups a `mixmatch bench --trace FILE` trace by frame phase: seq modulo `period` (default 6,
# the client frames per model step of the shipped model at 90 fps), and prints per phase the
# answers, the end-to-end p50 / p99 and the in-server p50 in ms (10 us resolution), and how
# many answers waited for a model step (in-server latency over `step_us`, default 300 us).
# Lockstep streams put every step on one phase; staggered ones spread them. POSIX awk.
#
#   awk -v period=6 -f scripts/lib/trace-by-phase.awk trace.tsv
function pct(h, ph, n, p,   want, cum, b) {
  want = p / 100 * n
  cum = 0
  for (b = 0; b <= maxb[ph]; b++) {
    cum += h[ph, b]
    if (cum >= want) return b / 100
  }
  return maxb[ph] / 100
}
BEGIN { FS = "\t"; if (period == "") period = 6; if (step_us == "") step_us = 300 }
FNR == 1 && $1 == "stream" { next }
NF >= 5 {
  ph = $2 % period
  n[ph]++
  b = int($4 / 10); e2e[ph, b]++; if (b > maxb[ph]) maxb[ph] = b
  c = int($5 / 10); srv[ph, c]++; if (c > maxs[ph]) maxs[ph] = c
  if ($5 > step_us) steps[ph]++
}
END {
  printf "%5s %8s %9s %9s %9s %8s\n", "phase", "answers", "e2e_p50", "e2e_p99", "srv_p50", "stepped"
  for (ph = 0; ph < period; ph++) {
    if (!(ph in n)) continue
    if (maxs[ph] > maxb[ph]) maxb[ph] = maxs[ph]
    printf "%5d %8d %9.2f %9.2f %9.2f %8d\n", ph, n[ph], pct(e2e, ph, n[ph], 50),
      pct(e2e, ph, n[ph], 99), pct(srv, ph, n[ph], 50), steps[ph] + 0
  }
}
