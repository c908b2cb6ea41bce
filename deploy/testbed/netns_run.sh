#!/usr/bin/env bash
# Multi-host testbed on one machine: one network namespace per robot, joined
# by a bridge in a hub namespace (10.200.0.0/16, robot j at 10.200.0.<j+1>).
# The leader's namespace hosts the estimator/controller, its camera and
# executor, and the recorder; follower j's namespace its vision service and
# executor. Every process talks UDPv4 only (no shared memory across "hosts"),
# with multicast discovery over the bridge. Everything is torn down on exit,
# also on failure or Ctrl-C.
#
# Usage (root): deploy/testbed/netns_run.sh SCENARIO [formation run options...]
#   (a drop-in for `formation run SCENARIO ...`, e.g. --out DIR --time-scale 1)
#   FORMATION_BIN  the build's bin directory (default: build/bin beside this script's repository)
#   TESTBED_TAG    a short tag making the namespace names unique (default: the PID modulo
#                  10000, or the next one whose namespaces do not exist)
#   TESTBED_LAUNCHERS  one (default): one launcher starts every robot's processes
#                  in its namespace; per-host: each namespace runs its own
#                  `formation run --host j` (as on separate machines: they find
#                  each other over DDS, no directory shared), robot j's outputs
#                  in OUT/hosts/robot<j>, the leader's in OUT; the run's exit
#                  code is the leader's, or the first failing host's.
set -euo pipefail
if (($# < 1)); then
  echo "usage: $0 SCENARIO [formation run options...]" >&2
  exit 2
fi
scenario=$1
shift
here=$(cd "$(dirname "$0")" && pwd)
bin=${FORMATION_BIN:-$here/../../build/bin}
if [[ $(id -u) -ne 0 ]]; then
  echo "$0: needs root (ip netns)" >&2
  exit 2
fi
# A tag whose hub namespace is free: PIDs modulo 10000 repeat, and a testbed
# killed with SIGKILL leaves its namespaces behind.
if [[ -n ${TESTBED_TAG:-} ]]; then
  tag=$TESTBED_TAG
  if ip netns list | grep -q "^fm$tag-hub\b"; then
    echo "$0: namespace fm$tag-hub exists (another testbed with TESTBED_TAG=$tag is running, or one was killed;" \
      "remove its namespaces with: ip netns list | grep '^fm$tag-' | cut -d' ' -f1 | xargs -rn1 ip netns del)" >&2
    exit 2
  fi
else
  tag=$(($$ % 10000))
  while ip netns list | grep -q "^fm$tag-hub\b"; do tag=$(((tag + 1) % 10000)); done
fi
q=$("$bin/formation" check "$scenario" --followers)

hub=fm$tag-hub
namespaces=()
children=()
cleanup() {
  for ns in "${namespaces[@]}" "$hub"; do ip netns del "$ns" 2>/dev/null || true; done
}
# The launchers run in the background so that a TERM reaches them at once
# (bash defers a trap until a foreground child exits); the namespaces go when
# they have.
stop() {
  ((${#children[@]} == 0)) || kill -TERM "${children[@]}" 2>/dev/null || true
  wait || true
  exit 130
}
trap cleanup EXIT
trap stop INT TERM

ip netns add "$hub"
ip -n "$hub" link set lo up
ip -n "$hub" link add br0 type bridge
# Flood multicast (no IGMP querier here): DDS discovery announcements reach every robot.
ip -n "$hub" link set br0 type bridge mcast_snooping 0
ip -n "$hub" link set br0 up
for ((j = 0; j <= q; j++)); do
  ns=fm$tag-robot$j
  ip netns add "$ns"
  namespaces+=("$ns")
  ip link add "fm${tag}h$j" type veth peer name "fm${tag}r$j"
  ip link set "fm${tag}h$j" netns "$hub"
  ip link set "fm${tag}r$j" netns "$ns"
  ip -n "$hub" link set "fm${tag}h$j" master br0
  ip -n "$hub" link set "fm${tag}h$j" up
  ip -n "$ns" link set "fm${tag}r$j" name eth0
  ip -n "$ns" addr add "10.200.$((j / 250)).$((j % 250 + 1))/16" dev eth0
  ip -n "$ns" link set eth0 up
  ip -n "$ns" link set lo up
  ip -n "$ns" route add 224.0.0.0/4 dev eth0
done
echo "testbed: $((q + 1)) robot namespaces (fm$tag-robot0..$q) on bridge $hub/br0"
if [[ ${TESTBED_LAUNCHERS:-one} != per-host ]]; then
  # Not exec: the EXIT trap must outlive the launcher to remove the namespaces.
  # The launcher is on the leader's host, to hear the processes' heartbeats.
  rc=0
  ip netns exec "fm$tag-robot0" "$bin/formation" run "$scenario" --udp-only --launch-prefix "ip netns exec fm$tag-robot{robot}" "$@" &
  children=($!)
  wait "${children[0]}" || rc=$?
  exit "$rc"
fi
# One launcher per namespace: the followers' first (any order works), each
# with its own output directory under the leader's --out.
args=("$@") out=out
for ((i = 0; i < ${#args[@]}; i++)); do
  if [[ ${args[i]} == --out ]]; then out=${args[i + 1]}; fi
done
pids=()
for ((j = 1; j <= q; j++)); do
  host_args=()
  for ((i = 0; i < ${#args[@]}; i++)); do
    if [[ ${args[i]} == --out ]]; then
      host_args+=(--out "$out/hosts/robot$j")
      i=$((i + 1))
    else
      host_args+=("${args[i]}")
    fi
  done
  mkdir -p "$out/hosts/robot$j"
  ip netns exec "fm$tag-robot$j" "$bin/formation" run "$scenario" --host "$j" --udp-only "${host_args[@]}" \
    >"$out/hosts/robot$j.launcher.log" 2>&1 &
  pids+=($!)
  children+=($!)
done
rc=0
ip netns exec "fm$tag-robot0" "$bin/formation" run "$scenario" --host 0 --udp-only "$@" &
children+=($!)
wait "${children[-1]}" || rc=$?
for ((j = 1; j <= q; j++)); do
  host_rc=0
  wait "${pids[j - 1]}" || host_rc=$?
  if ((host_rc != 0)); then
    echo "testbed: host $j's launcher exited $host_rc (its log: $out/hosts/robot$j.launcher.log):" >&2
    tail -n 5 "$out/hosts/robot$j.launcher.log" >&2
    ((rc != 0 && rc != 3)) || rc=$host_rc
  fi
done
exit "$rc"
