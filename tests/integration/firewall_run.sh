#!/usr/bin/env bash
# A robot on two networks (label netns, root): what keeps a host of the other
# network out. Namespace R is the robot, on the robots' network (10.77.1.0/24,
# with namespace L: another robot's address) and on another one (10.77.2.0/24,
# with namespace X: a stranger). Two short paper runs in R (UDPv4 only):
#  1. `formation run --interface <R's robots'-network address>`: X, listening
#     to the domain's multicast, hears no participant, and datagrams it sends to
#     R's other address reach no socket (the processes' RTPS guards count none);
#  2. no --interface, deploy/firewall/formation.nft loaded in R with the
#     robots' addresses and the domain's ports put in: X's datagrams reach no
#     socket.
# In both, the same datagrams from L reach the run (the guards refuse and count
# them): the count is live, so the zero above is the mitigation's.
# Usage: firewall_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -uo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
mkdir -p "$out"
if [[ $(id -u) -ne 0 ]]; then
  echo "firewall_run.sh: needs root (ip netns, nft)" >&2
  exit 2
fi
tag=fw$domain
R=$tag-robot L=$tag-lab X=$tag-other
cleanup() { for ns in $R $L $X; do ip netns del "$ns" 2> /dev/null || true; done; }
trap cleanup EXIT
cleanup
for ns in $R $L $X; do ip netns add "$ns" && ip -n "$ns" link set lo up || exit 2; done
# veth pairs: R's rA with L's lA (the robots' network), R's rB with X's xB.
ip link add "${tag}rA" type veth peer name "${tag}lA" || exit 2
ip link add "${tag}rB" type veth peer name "${tag}xB" || exit 2
ip link set "${tag}rA" netns $R && ip link set "${tag}lA" netns $L
ip link set "${tag}rB" netns $R && ip link set "${tag}xB" netns $X
ip -n $R addr add 10.77.1.1/24 dev "${tag}rA" && ip -n $R link set "${tag}rA" up
ip -n $R addr add 10.77.2.1/24 dev "${tag}rB" && ip -n $R link set "${tag}rB" up
ip -n $L addr add 10.77.1.2/24 dev "${tag}lA" && ip -n $L link set "${tag}lA" up
ip -n $X addr add 10.77.2.2/24 dev "${tag}xB" && ip -n $X link set "${tag}xB" up
# Multicast (discovery) leaves each of L and X by its only link.
ip -n $L route add 224.0.0.0/4 dev "${tag}lA"
ip -n $X route add 224.0.0.0/4 dev "${tag}xB"
paper_first "$src" "$out/paper.pbtxt" 14.0 || exit 2

# phase NAME [RUN_ARGS...]: a run in R; X sends to R's other address, then L to
# R's robots'-network address, each `unknown_ranges` for 2 s after listening 2 s.
phase() {
  local name=$1
  shift
  ip netns exec $R "$bin/formation" run "$out/paper.pbtxt" --udp-only --domain "$domain" --out "$out/$name" "$@" \
    > "$out/$name.log" 2>&1 &
  local pid=$!
  for _ in $(seq 600); do grep -q "^  t = " "$out/$name.log" 2> /dev/null && break; sleep 0.1; done
  ip netns exec $X "$bin/formation_hostile" --domain "$domain" --to 10.77.2.1 --case unknown_ranges \
    --listen 2 --seconds 2 --rate 2000 > "$out/$name.other.json"
  sleep 1
  ip netns exec $L "$bin/formation_hostile" --domain "$domain" --to 10.77.1.1 --case unknown_ranges \
    --listen 2 --seconds 2 --rate 2000 > "$out/$name.lab.json"
  wait "$pid"
  echo $? > "$out/$name.rc"
  "$bin/formation" export "$out/$name/record.pb" --csv "$out/$name/csv" > /dev/null
}

phase interface --interface 10.77.1.1
# The shipped rules, with this testbed's addresses (R's two, L's) and domain.
lo=$((7400 + 250 * domain))
sed -e "s/10.0.0.1, 10.0.0.2, 10.0.0.3/10.77.1.1, 10.77.2.1, 10.77.1.2/" -e "s/7400-7649/$lo-$((lo + 249))/" \
  "$src/deploy/firewall/formation.nft" > "$out/formation.nft"
grep -q "10.77.1.2" "$out/formation.nft" && grep -q "$lo-" "$out/formation.nft" || {
  echo "FAIL deploy/firewall/formation.nft: its robots' set or port range is not where this test puts the testbed's"
  exit 1
}
ip netns exec $R nft -f "$out/formation.nft" || exit 1
phase firewall

/usr/bin/python3 - "$out" "$src/tests/integration" <<'PY'
import csv, json, sys
out = sys.argv[1]
sys.path.insert(0, sys.argv[2])
from checks import Checks
check = Checks()

for name in ("interface", "firewall"):
    beats = {}  # node -> [(stamp_ns, wire_refused)]
    for r in csv.DictReader(open(f"{out}/{name}/csv/health.csv")):
        beats.setdefault(r["topic"], []).append((int(r["stamp_ns"]), int(r["wire_refused"] or 0)))
    def refused(t):
        """Datagrams the run's guards had refused by t [ns]: each process's last heartbeat at or before t."""
        return sum(max((b for b in bs if b[0] <= t), default=(0, 0))[1] for bs in beats.values())
    other = json.load(open(f"{out}/{name}.other.json"))
    lab = json.load(open(f"{out}/{name}.lab.json"))
    settle = 1_000_000_000  # a heartbeat every 0.5 s: the count of a window is read 1 s after it
    from_other = refused(other["end_ns"] + settle) - refused(other["start_ns"])
    from_lab = refused(lab["end_ns"] + settle) - refused(lab["start_ns"])
    print(f"{name}: the other network's host heard {other['participants_heard']} participant(s), sent {other['datagrams']}, "
          f"the guards refused {from_other} of them; the robots' network's host heard {lab['participants_heard']}, "
          f"sent {lab['datagrams']}, refused {from_lab}")
    check(other["datagrams"] > 1000 and lab["datagrams"] > 1000, f"{name}: both senders sent ({other['datagrams']}, {lab['datagrams']})")
    check(from_other == 0, f"{name}: no datagram from the other network reached a socket of the run ({from_other} refused)")
    check(from_lab > 0, f"{name}: the robots' network's datagrams reached the run ({from_lab} refused): the count is live")
    check(lab["participants_heard"] >= 8, f"{name}: the robots' network hears the run's participants ({lab['participants_heard']})")
    if name == "interface":
        check(other["participants_heard"] == 0, f"{name}: the other network hears no announcement ({other['participants_heard']})")
    rc = int(open(f"{out}/{name}.rc").read())
    check(rc in (0, 3), f"{name}: formation run exited {rc} (0, or 3: degraded by the robots' network's datagrams)")
check.exit()
PY
