#!/usr/bin/env bash
# Where the CPU goes in a run: `formation run` with the given options, and
# `perf record` system-wide (cpu-clock, 499 Hz, call graphs) over SECONDS of
# wall time from the run's start; then the share per process and per library
# (OUT/profile_by_dso.txt) and the top symbols (OUT/profile_symbols.txt).
# Figures, not pass/fail (label bench).
# Usage: profile_run.sh BIN_DIR OUT_DIR SECONDS SCENARIO [formation run options...]
set -euo pipefail
bin=$1 out=$2 secs=$3 scenario=$4
shift 4
command -v perf >/dev/null || { echo "$0: needs perf (apt-get install linux-perf)" >&2; exit 2; }
mkdir -p "$out"
"$bin/formation" run "$scenario" --out "$out/run" "$@" >"$out/run.log" 2>&1 &
run=$!
# From the run's start (the epoch), not its discovery.
for _ in $(seq 1 600); do [[ -f $out/run/start/epoch ]] && break; sleep 0.1; done
sleep 1
perf record -o "$out/perf.data" -a -g -F 499 -- sleep "$secs" >"$out/perf.log" 2>&1
wait $run || echo "$0: the run failed (see $out/run.log)" >&2
# head closes the pipes early: perf report's SIGPIPE is not a failure.
set +o pipefail
perf report -i "$out/perf.data" --no-children --sort comm,dso --stdio 2>/dev/null | grep -v "^$" |
  grep -E "^ +[0-9]" | head -40 >"$out/profile_by_dso.txt"
perf report -i "$out/perf.data" --no-children --sort dso,sym --stdio -g none 2>/dev/null | grep -v "^$" |
  grep -E "^ +[0-9]" | head -60 >"$out/profile_symbols.txt"
echo "CPU samples by process and library ($out/profile_by_dso.txt):"
head -25 "$out/profile_by_dso.txt"
echo "top symbols ($out/profile_symbols.txt):"
head -25 "$out/profile_symbols.txt"
