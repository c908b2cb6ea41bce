#!/usr/bin/env bash
# Integration: a scenario as separate processes over Fast DDS, checked against
# the in-process simulator (tests/integration/check_run.py).
# Usage: distributed_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR SCENARIO TIME_SCALE [check_run.py options...]
#        [-- formation run options...]
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4 scenario=$5 scale=$6
source "$src/tests/integration/run_lib.sh"
shift 6
checks=() run_opts=()
while (($#)); do
  if [[ $1 == -- ]]; then shift; run_opts=("$@"); break; fi
  checks+=("$1"); shift
done
rm -rf "$out"
# SECURITY=1: DDS Security, with material made for the scenario's robots.
if [[ ${SECURITY:-} == 1 ]]; then
  bash "$src/deploy/security/make_security.sh" "$out/security" "$("$bin/formation" check "$src/deploy/scenarios/$scenario" --followers)" >/dev/null
  run_opts+=(--security "$out/security")
fi
# TESTBED=netns: each robot's processes in a network namespace of their own (deploy/testbed).
# TESTBED=container: one container per robot (docker/podman_run.sh, rootful podman).
if [[ ${TESTBED:-} == netns ]]; then
  run=(env FORMATION_BIN="$bin" "$src/deploy/testbed/netns_run.sh")
elif [[ ${TESTBED:-} == container ]]; then
  run=("$src/docker/podman_run.sh")
else
  run=("$bin/formation" run)
fi
formation_run "${run[@]}" "$src/deploy/scenarios/$scenario" --time-scale "$scale" --domain "$domain" --out "$out/run" \
  "${run_opts[@]}"
"$bin/formation" sim "$src/deploy/scenarios/$scenario" --trials 15 --seed 1 --out "$out/sim" >/dev/null
/usr/bin/python3 "$src/tests/integration/check_run.py" --run "$out/run" --sim "$out/sim" "${checks[@]}"
