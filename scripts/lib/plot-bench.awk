# SVG chart of scripts/bench-server.sh sweeps: p99 latency (log scale) against stream count,
# one solid line (end-to-end) and one dashed line (in-server) per setting, with the budget.
#
#   awk -v budget=11 -f scripts/lib/plot-bench.awk ROWS... > chart.svg
#
# Input rows: "SETTING STREAMS E2E_P99_MS SERVER_P99_MS" (SETTING without spaces); several rows
# for one setting and stream count (repeated sweeps) are reduced to their median.
function median(list,   n, a, i, j, t) {
  n = split(list, a, " ")
  for (i = 2; i <= n; i++) for (j = i; j > 1 && a[j - 1] + 0 > a[j] + 0; j--) { t = a[j]; a[j] = a[j - 1]; a[j - 1] = t }
  return n % 2 ? a[(n + 1) / 2] : (a[n / 2] + a[n / 2 + 1]) / 2
}
function ylog(v) { if (v < ymin) v = ymin; if (v > ymax) v = ymax; return top + h - h * (log(v) - log(ymin)) / (log(ymax) - log(ymin)) }
function xpos(n) { return left + w * (n - nmin) / (nmax - nmin) }
NF >= 4 {
  key = $1 SUBSEP $2
  if (!(key in e2e)) { cnt[$1]++; ns[$1, cnt[$1]] = $2 }
  e2e[key] = e2e[key] " " $3; srv[key] = srv[key] " " $4
  if (!($1 in seen)) { seen[$1] = 1; order[++nset] = $1 }
  if (nmin == "" || $2 < nmin) nmin = $2
  if (nmax == "" || $2 > nmax) nmax = $2
}
END {
  if (nset == 0) { print "plot-bench: no rows" > "/dev/stderr"; exit 1 }
  if (budget == "") budget = 11
  if (nmax == nmin) nmax = nmin + 1
  vmax = budget
  for (k in e2e) { v = median(e2e[k]) + 0; if (v > vmax) vmax = v }
  ymin = 1; ymax = 10 ^ int(log(vmax) / log(10) + 0.999999); left = 70; top = 30; w = 560; h = 300
  decades = int(log(ymax) / log(10) + 0.5)
  split("#1f77b4 #d62728 #2ca02c #9467bd #ff7f0e #8c564b", col, " ")
  printf "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" font-family=\"sans-serif\" font-size=\"12\">\n", left + w + 20, top + h + 60 + 18 * nset
  printf "<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n"
  printf "<text x=\"%d\" y=\"18\" font-size=\"14\">p99 latency vs concurrent 90 fps streams (solid: end-to-end, dashed: in server)</text>\n", left
  for (e = 0; e <= decades; e++) {
    v = 10 ^ e; y = ylog(v)
    printf "<line x1=\"%d\" y1=\"%.1f\" x2=\"%d\" y2=\"%.1f\" stroke=\"#ddd\"/>\n", left, y, left + w, y
    printf "<text x=\"%d\" y=\"%.1f\" text-anchor=\"end\">%g ms</text>\n", left - 6, y + 4, v
  }
  yb = ylog(budget)
  printf "<line x1=\"%d\" y1=\"%.1f\" x2=\"%d\" y2=\"%.1f\" stroke=\"black\" stroke-dasharray=\"2,3\"/>\n", left, yb, left + w, yb
  printf "<text x=\"%d\" y=\"%.1f\">budget %g ms</text>\n", left + 4, yb - 4, budget
  for (s = 1; s <= nset; s++) {
    name = order[s]
    for (i = 1; i <= cnt[name]; i++) xs[i] = ns[name, i] + 0
    for (i = 2; i <= cnt[name]; i++) for (j = i; j > 1 && xs[j - 1] > xs[j]; j--) { t = xs[j]; xs[j] = xs[j - 1]; xs[j - 1] = t }
    pe = ""; ps = ""
    for (i = 1; i <= cnt[name]; i++) {
      k = name SUBSEP xs[i]
      pe = pe sprintf("%.1f,%.1f ", xpos(xs[i]), ylog(median(e2e[k])))
      ps = ps sprintf("%.1f,%.1f ", xpos(xs[i]), ylog(median(srv[k])))
      if (s == 1) printf "<text x=\"%.1f\" y=\"%d\" text-anchor=\"middle\">%d</text>\n", xpos(xs[i]), top + h + 16, xs[i]
    }
    printf "<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"2\" points=\"%s\"/>\n", col[(s - 1) % 6 + 1], pe
    printf "<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"2\" stroke-dasharray=\"6,4\" points=\"%s\"/>\n", col[(s - 1) % 6 + 1], ps
    ly = top + h + 40 + 18 * (s - 1)
    printf "<line x1=\"%d\" y1=\"%d\" x2=\"%d\" y2=\"%d\" stroke=\"%s\" stroke-width=\"2\"/>\n", left, ly - 4, left + 24, ly - 4, col[(s - 1) % 6 + 1]
    label = name; gsub(/_/, " ", label)
    printf "<text x=\"%d\" y=\"%d\">%s</text>\n", left + 30, ly, label
  }
  printf "<text x=\"%d\" y=\"%d\" text-anchor=\"middle\">streams</text>\n", left + w / 2, top + h + 30
  print "</svg>"
}
