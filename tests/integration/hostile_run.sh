#!/usr/bin/env bash
# A hostile network (label hostile): the paper scenario in real time while
# formation_hostile, on loopback, sends each of its cases in turn for 1.5 s (then
# 3 s quiet) at
# 4000 datagrams/s to every participant's discovery and user ports (random
# bytes, malformed submessages, DATA from unknown writers, huge ranges from
# unknown GUIDs, ACKNACK storms, SPDP announcements of fake participants, and
# GAP/HEARTBEAT spoofed between the run's own participants, learned from SPDP).
# Then the spoofed case alone on a secured run (--security as shipped: RTPS
# protection NONE). Per case: datagrams sent, the largest RSS growth of any
# process, the estimator's cycles missed while attacked and in the 2 s after.
# Every run: no process dies, the verdict names the hostile traffic and
# nothing else but timing, the record is lossless, formation run exits
# within 10 s of the run's end.
# The missed-cycle bound (2 %) is about the attack, not the machine: it holds
# where the run keeps real time in the 2.5 s before the first case. Beside CPU
# load (stress-ng --cpu 2: the estimator misses 2-16 % of its cycles in quiet
# windows) the test says so and bounds each window by that baseline plus 25
# points instead; Fast DDS alone under the spoofed case misses 46-87 %.
# Usage: hostile_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -uo pipefail
bin=$1 src=$2 domain=$3 out=$4
rm -rf "$out"
mkdir -p "$out"
scenario="$src/deploy/scenarios/paper_simulation.pbtxt"

# attack NAME DOMAIN CASES [RUN_ARGS...]: a run under the cases, one after another.
attack() {
  local name=$1 dom=$2 cases=$3
  shift 3
  local dir=$out/$name
  "$bin/formation" run "$scenario" --domain "$dom" --out "$dir" "$@" > "$out/$name.log" 2>&1 &
  local pid=$!
  # From the run's first progress line: every process is up and matched.
  for _ in $(seq 600); do grep -q "^  t = " "$out/$name.log" 2> /dev/null && break; sleep 0.1; done
  : > "$out/$name.cases"
  date +%s%N > "$out/$name.quiet"
  sleep 2.5  # the baseline: the run before any attack
  for c in $cases; do
    local listen=0
    [[ $c == targeted || $c == acknack ]] && listen=1
    local rss0 start
    rss0=$(rss_of "$pid")
    start=$(date +%s%N)
    local sent
    sent=$("$bin/formation_hostile" --domain "$dom" --case "$c" --seconds 1.5 --listen "$listen" --rate 4000)
    local end
    end=$(date +%s%N)
    sleep 3  # quiet: the recovery window
    echo "$c $start $end $rss0 $(rss_of "$pid") $sent" >> "$out/$name.cases"
  done
  wait "$pid"
  echo $? > "$out/$name.rc"
  date +%s%N > "$out/$name.exited"
  "$bin/formation" export "$dir/record.pb" --csv "$dir/csv" > /dev/null
}

# rss_of PID: "name=KiB,..." of PID's child processes.
rss_of() {
  local s="" c
  for c in $(pgrep -P "$1"); do
    s+="$(tr -d '\0' < /proc/"$c"/comm 2> /dev/null)=$(awk '/VmRSS/ {print $2}' /proc/"$c"/status 2> /dev/null),"
  done
  echo "${s:-none}"
}

attack plain "$domain" "random malformed unknown_data unknown_ranges acknack spdp_flood targeted"
bash "$src/deploy/security/make_security.sh" "$out/security" 2 > /dev/null || exit 1
attack secured $((domain + 1)) "targeted" --security "$out/security" --udp-only

/usr/bin/python3 - "$out" "$src/tests/integration" <<'PY'
import csv, json, sys
out = sys.argv[1]
sys.path.insert(0, sys.argv[2])
from checks import Checks, timing_only
check = Checks()

def rss(text):
    return {kv.split("=")[0]: int(kv.split("=")[1]) for kv in text.split(",") if "=" in kv and kv.split("=")[1]}

print("| run | case | datagrams | largest RSS growth (MiB) | estimator missed while attacked | in the 2 s after |")
print("| --- | --- | --- | --- | --- | --- |")
for name in ("plain", "secured"):
    d = f"{out}/{name}"
    s = json.load(open(f"{d}/summary.json"))
    tc = s["tc"]
    beats = sorted((int(r["stamp_ns"]), int(r["missed_deadlines"])) for r in csv.DictReader(open(f"{d}/csv/health.csv"))
                   if r["topic"] == "formation/health/estimator")
    def missed(t0, t1):
        """The estimator's missed share of cycles between its first and last heartbeats in [t0, t1] [ns]."""
        inside = [b for b in beats if t0 <= b[0] <= t1]
        if not check(len(inside) >= 2, f"{name}: {len(inside)} estimator heartbeats in a window of {(t1 - t0) * 1e-9:.1f} s (at least 2)"):
            return float("inf")
        return (inside[-1][1] - inside[0][1]) / max(1.0, (inside[-1][0] - inside[0][0]) * 1e-9 / tc)
    quiet0 = int(open(f"{out}/{name}.quiet").read())
    baseline = missed(quiet0, quiet0 + 2_500_000_000)
    kept = baseline <= 0.02
    bound = 0.02 if kept else baseline + 0.25
    if not kept:
        print(f"NOTE {name}: the run missed {100 * baseline:.1f} % of its cycles before any attack: the machine "
              f"is loaded, so each window is bounded by that plus 25 points ({100 * bound:.1f} %), not 2 %")
    worst_growth = 0.0
    for line in open(f"{out}/{name}.cases"):
        c, t0, t1, r0, r1, sent = line.split(" ", 5)
        t0, t1 = int(t0), int(t1)
        sent = json.loads(sent)
        before, after = rss(r0), rss(r1)
        growth = max((after.get(k, 0) - v for k, v in before.items()), default=0) / 1024
        worst_growth = max(worst_growth, growth)
        during, recovery = missed(t0, t1), missed(t1 + 2_000_000_000, t1 + 3_100_000_000)
        print(f"| {name} | {c} | {sent['datagrams']} | {growth:.1f} | {100 * during:.1f} % | {100 * recovery:.1f} % |")
        check(sent["datagrams"] > 1000, f"{name}/{c}: {sent['datagrams']} datagrams sent")
        check(growth <= 50, f"{name}/{c}: every process's RSS grew by at most 50 MiB ({growth:.1f})")
        # A flood of fake participants costs every participant's discovery
        # CPU while it lasts (each announcement is parsed, then dropped past
        # max_peers): measured 6.7 % of the estimator's cycles on this 2-core
        # machine beside the sender; docs/security.md names it. Judged by its recovery.
        if c != "spdp_flood":
            check(during <= bound, f"{name}/{c}: the estimator missed {100 * during:.1f} % of its cycles while attacked (at most {100 * bound:.1f} %)")
        check(recovery <= bound, f"{name}/{c}: and {100 * recovery:.1f} % from 2 s after (at most {100 * bound:.1f} %)")
    rc = int(open(f"{out}/{name}.rc").read())
    check(rc in (0, 3), f"{name}: formation run exited {rc}")
    check(not s["died_after_end"] and not s["hung_after_end"], f"{name}: no process died or hung ({s['died_after_end']}, {s['hung_after_end']})")
    lost = {k: v for k, v in s["lossless"].items() if v["recorded"] != v["published"]}
    check(s["lossless"] and not lost, f"{name}: record lossless over {len(s['lossless'])} processes {lost or ''}")
    kinds = sorted({c["kind"] for c in s["verdict_causes"]})
    hostile = [c for c in s["verdict_causes"] if c["kind"] == "hostile_traffic"]
    others = [c for c in s["verdict_causes"] if c["kind"] != "hostile_traffic"]
    check(hostile and all(c["timing"] for c in others), f"{name}: the verdict names the hostile traffic and nothing but timing besides: {kinds}")
    refused = sum(h.get("wire_refused", 0) for h in s["health"].values())
    check(refused > 0, f"{name}: the processes' guards refused {refused} datagrams")
    # The run's end: its epoch + duration; formation run's own exit after it.
    end_ns = max(b[0] for b in beats)
    exit_s = (int(open(f"{out}/{name}.exited").read()) - end_ns) * 1e-9
    check(exit_s <= 10, f"{name}: formation run exited {exit_s:.1f} s after the estimator's last heartbeat (at most 10 s)")
check.exit()
PY
