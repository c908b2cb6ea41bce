#!/usr/bin/env bash
# The DDS floor next to the project's hops, in one invocation: a ping-pong
# between two processes on bare Fast DDS entities (formation_pingpong --raw)
# and over the project's transport, alternating, ROUNDS times each; then the
# paper scenario as the distributed system (its frame -> command and pose ->
# frame hops include the nodes' work and their waits for inputs). Figures, not
# pass/fail (label bench).
# Usage: pingpong.sh BIN_DIR SOURCE_DIR OUT_DIR [--udp-only]     ROUNDS (env, default 2)
set -euo pipefail
bin=$1 src=$2 out=$3
shift 3
mkdir -p "$out"
: >"$out/floor.txt"
pong=""
trap '[[ -z $pong ]] || kill $pong 2>/dev/null || true' EXIT
for ((round = 1; round <= ${ROUNDS:-2}; round++)); do
  for mode in --raw ""; do
    "$bin/formation_pingpong" --role pong --domain 81 $mode "$@" &
    pong=$!
    "$bin/formation_pingpong" --role ping --domain 81 --angles 4 $mode "$@" | tee -a "$out/floor.txt"
    kill $pong; wait $pong 2>/dev/null || true
    pong=""
  done
done
"$bin/formation" run "$src/deploy/scenarios/paper_simulation.pbtxt" --domain 82 --out "$out/run" "$@" >"$out/run.log"
echo "the project's hops (paper scenario, q = 2), source stamp to source stamp:"
sed -n '/control-loop hops/,/^record/p' "$out/run.log" | sed '1d;$d'
sed -n '/latency, source stamp to recorder/,/^control-loop/p' "$out/run.log" | grep -E "command|observations"
