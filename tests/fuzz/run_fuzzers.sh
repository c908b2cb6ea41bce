#!/usr/bin/env bash
# Builds nothing: runs each libFuzzer target of a FORMATION_FUZZ build for a
# bounded time, from the saved corpus (tests/fuzz/corpus/<target>) and fresh
# seeds (the shipped scenarios, frames and payloads made by fuzz_make_seeds).
# Fails on the first crash, leak, sanitizer report or timeout; the input that
# caused it is left in BUILD_DIR/fuzz-artifacts/.
# Usage: run_fuzzers.sh BUILD_DIR [SECONDS_PER_TARGET (default 60)]
set -euo pipefail
build=$1 seconds=${2:-60}
src=$(cd "$(dirname "$0")/../.." && pwd)
work=$build/fuzz-work
rm -rf "$work"
mkdir -p "$work/seeds/scenario" "$build/fuzz-artifacts"
cp "$src"/deploy/scenarios/*.pbtxt "$work/seeds/scenario/"
"$build/bin/fuzz_make_seeds" "$work/seeds" >/dev/null
# One target on each core: two at a time, each its full time.
fuzz_one() {
  local target=$1
  mkdir -p "$work/corpus/$target" "$work/seeds/$target"
  local saved=$src/tests/fuzz/corpus/$target
  local dirs=("$work/corpus/$target" "$work/seeds/$target")
  [[ -d $saved ]] && dirs+=("$saved")
  if ! "$build/bin/fuzz_$target" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
      -artifact_prefix="$build/fuzz-artifacts/$target-" -print_final_stats=1 "${dirs[@]}" \
      >"$work/$target.log" 2>&1; then
    tail -40 "$work/$target.log"
    echo "fuzz_$target: FAILED (input in $build/fuzz-artifacts/)"
    return 1
  fi
  echo "fuzz_$target: ${seconds} s, $(grep -E "stat::number_of_executed_units|stat::peak_rss_mb" "$work/$target.log" | tr '\n' ' ')corpus $(ls "$work/corpus/$target" | wc -l) new inputs"
}
failed=0
targets=(scenario observations detector foxglove rtps_guard)
for ((i = 0; i < ${#targets[@]}; i += 2)); do
  pids=()
  for target in "${targets[@]:i:2}"; do
    fuzz_one "$target" & pids+=($!)
  done
  for pid in "${pids[@]}"; do wait "$pid" || failed=1; done
  [[ $failed == 0 ]] || exit 1
done
echo "fuzz: all targets ran ${seconds} s without a finding"
