#!/usr/bin/env bash
# Builds nothing: runs each libFuzzer target of a FORMATION_FUZZ build for a
# bounded time, from the saved corpus (tests/fuzz/corpus/<target>) and fresh
# seeds (the shipped scenarios, frames and payloads made by fuzz_make_seeds).
# Fails on the first crash, leak, sanitizer report or timeout; the input that
# caused it is left in BUILD_DIR/fuzz-artifacts/. Then replays the saved
# findings (tests/fuzz/findings).
# Usage: run_fuzzers.sh BUILD_DIR [SECONDS_PER_TARGET (default 60)]
set -euo pipefail
build=$1 seconds=${2:-60}
src=$(cd "$(dirname "$0")/../.." && pwd)
work=$build/fuzz-work
rm -rf "$work"
mkdir -p "$work/seeds/scenario" "$build/fuzz-artifacts"
cp "$src"/deploy/scenarios/*.pbtxt "$work/seeds/scenario/"
"$build/bin/fuzz_make_seeds" "$work/seeds" >/dev/null
# The library's receive path starts from the same RTPS datagrams as the guard.
cp -r "$work/seeds/rtps_guard" "$work/seeds/fastdds_receive"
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
targets=(scenario observations detector foxglove rtps_guard fastdds_receive)
for ((i = 0; i < ${#targets[@]}; i += 2)); do
  pids=()
  for target in "${targets[@]:i:2}"; do
    fuzz_one "$target" & pids+=($!)
  done
  for pid in "${pids[@]}"; do wait "$pid" || failed=1; done
  [[ $failed == 0 ]] || exit 1
done
# The saved findings (tests/fuzz/findings/<raw target>/): each still breaks the
# library alone, and the guarded target, the product's receive path, survives it.
for dir in "$src"/tests/fuzz/findings/*/; do
  raw=$(basename "$dir") guarded=${raw%_raw}
  for input in "$dir"*; do
    if "$build/bin/fuzz_$raw" "$input" >"$work/replay.log" 2>&1; then
      echo "finding $(basename "$input"): fuzz_$raw no longer breaks on it (the library changed? see tests/fuzz/findings/README.md)"
    fi
    if ! "$build/bin/fuzz_$guarded" "$input" >"$work/replay.log" 2>&1; then
      tail -20 "$work/replay.log"
      echo "finding $(basename "$input"): fuzz_$guarded breaks on it: the mitigation does not hold"
      exit 1
    fi
  done
  echo "findings of fuzz_$raw: $(ls "$dir" | wc -l) inputs replayed; fuzz_$guarded survives each"
done
echo "fuzz: all targets ran ${seconds} s without a finding"
