# Sourced by the scripts that run mixmatch-server on a free loopback port for a while.
#
#   mm_workdir PREFIX
#       makes $work (a temporary folder); on exit the server, if running, gets SIGTERM and
#       $work is removed.
#   mm_start_server CLIENT_BIN COMMAND...
#       runs COMMAND (the server binary and its flags, optionally behind a wrapper such as
#       taskset) with --host 127.0.0.1 --port 0 added, its log in $work/server.log, and waits
#       until it answers health SERVING (its models are loaded). Sets server_pid, port (the
#       port it chose) and metrics (its /metrics URL; empty with --metrics-port -1). Exits with
#       the log when the server exits early or is not ready within 60 s.
#   mm_stop_server
#       SIGTERM (drain, then exit) and wait.

mm_workdir() {
  work=$(mktemp -d "${TMPDIR:-/tmp}/$1.XXXXXX")
  server_pid=""
  trap mm_cleanup EXIT
}

mm_cleanup() {
  if [ -n "${server_pid:-}" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
  fi
  rm -rf "$work"
}

mm_start_server() {
  local client=$1
  shift
  "$@" --host 127.0.0.1 --port 0 >"$work/server.log" 2>&1 &
  server_pid=$!
  port="" metrics=""
  for _ in $(seq 1 600); do
    if ! kill -0 "$server_pid" 2>/dev/null; then
      echo "mixmatch-server exited early:" >&2
      cat "$work/server.log" >&2
      exit 1
    fi
    port=$(sed -n 's/.*listening on 127.0.0.1:\([0-9]*\).*/\1/p' "$work/server.log" | head -1)
    if [ -n "$port" ] &&
      "$client" --server "127.0.0.1:$port" --retries 1 --timeout 1 health >/dev/null 2>&1; then
      metrics=$(sed -n 's|.*metrics on \(http://[^ ]*\).*|\1|p' "$work/server.log" | head -1)
      return 0
    fi
    sleep 0.1
  done
  echo "mixmatch-server did not become ready:" >&2
  cat "$work/server.log" >&2
  exit 1
}

mm_stop_server() {
  kill -TERM "$server_pid"
  wait "$server_pid"
  server_pid=""
}
