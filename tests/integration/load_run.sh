#!/usr/bin/env bash
# Nothing lost under load (label load, root: SCHED_FIFO): the paper scenario in
# real time, its control path SCHED_FIFO (--realtime 10), three times with both
# CPUs loaded beside it (tests/bench/steal.py's bursts at priority 50 and two
# busy loops at normal priority), then once with the recorder stopped for 5 s
# mid-run (SIGSTOP: a recorder, or its host, that stalls). Every run's record
# must hold every sample every process reports having published.
# Usage: load_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
scenario=$src/deploy/scenarios/paper_simulation.pbtxt
rm -rf "$out"
mkdir -p "$out"
load_pids=()
stop_load() {
  for p in "${load_pids[@]}"; do kill "$p" 2>/dev/null || true; done
  load_pids=()
}
trap stop_load EXIT

lossless() {  # RUN_DIR: fails naming what is missing
  /usr/bin/python3 - "$1" <<'PY'
import json, sys
s = json.load(open(f"{sys.argv[1]}/summary.json"))
bad = {k: v for k, v in s["lossless"].items() if v["recorded"] < v["published"] or v.get("missing_seq")}
for k, v in sorted(s["lossless"].items()):
    print(f"  {k:10s} published {v['published']:6d}  recorded {v['recorded']:6d}  missing {len(v.get('missing_seq', []))}")
print(("PASS" if not bad else "FAIL") + f" {sys.argv[1]}: " + ("every sample recorded" if not bad else "missing in " + ", ".join(sorted(bad))))
sys.exit(1 if bad else 0)
PY
}

failed=0
for i in 1 2 3; do
  /usr/bin/python3 "$src/tests/bench/steal.py" --burst-ms 40 --period-ms 250 --seconds 120 >"$out/steal$i.log" 2>&1 &
  load_pids+=($!)
  for _ in 1 2; do
    sh -c 'while :; do :; done' &
    load_pids+=($!)
  done
  formation_run "$bin/formation" run "$scenario" --realtime 10 --domain "$domain" --out "$out/load$i" >"$out/load$i.log"
  stop_load
  lossless "$out/load$i" || failed=1
done

"$bin/formation" run "$scenario" --domain "$domain" --out "$out/stall" >"$out/stall.log" 2>&1 &
run=$!
# The recorder's pid once it runs, then 5 s stopped from t of about 10 s.
for _ in $(seq 100); do
  rec=$(pgrep -f "formation_recorder.*$out/stall/" | head -1 || true)
  [[ -n $rec ]] && break
  sleep 0.1
done
sleep 12
kill -STOP "$rec"
sleep 5
kill -CONT "$rec"
rc=0
wait "$run" || rc=$?
((rc == 0 || rc == 3)) || { echo "FAIL the stalled run exited $rc"; tail -20 "$out/stall.log"; exit 1; }
lossless "$out/stall" || failed=1
exit "$failed"
