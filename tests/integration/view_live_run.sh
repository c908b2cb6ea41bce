#!/usr/bin/env bash
# The live view during a real run (the paper's simulation, real time, q = 2):
# headless Chromium loads the page and every robot is drawn within 5 cm of its
# recorded pose at the time the page shows, in the robot's colour, with the
# charts moving and frames coming (their rate, >= 20 a second, is
# bench.view_cpu's: a loaded machine starves a browser); Foxglove's own client
# (@foxglove/ws-protocol) decodes at least 100 messages of every channel with
# the advertised schemas; a hostile client (bad JSON, unknown op, unoffered op,
# a channel that does not exist, a 100 MB frame, one that never reads) gets
# error statuses and closed connections while a fresh client is still
# served; and the run ends as it would without the view.
# Usage: view_live_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR NODE_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4 node_dir=$5
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
mkdir -p "$out"
port=$(free_port)
run_id=7e57c001
"$bin/formation" run "$src/deploy/scenarios/paper_simulation.pbtxt" --time-scale 1 --run-id $run_id \
  --domain "$domain" --out "$out/run" --view "$port" > "$out/run.log" 2>&1 &
run_pid=$!
export NODE_PATH=$node_dir/node_modules
rc_fox=0 rc_hostile=0 rc_page=0
# The browser first (it waits for the view), so that its start is not in the samples.
node "$src/tests/view/page_check.js" "http://127.0.0.1:$port/" 3 8 "$out/page.json" "$out/view.png" &
page_pid=$!
# The view is up once it shows the three robots.
for _ in $(seq 1 300); do
  if curl -sf "http://127.0.0.1:$port/state.json" 2> /dev/null | /usr/bin/python3 -c \
      'import json, sys; sys.exit(0 if len(json.load(sys.stdin)["robots"]) == 3 else 1)' 2> /dev/null; then break; fi
  sleep 0.1
done
node "$src/tests/view/foxglove_client.js" "ws://127.0.0.1:$port/" 100 40 "$out/foxglove.json" &
fox_pid=$!
/usr/bin/python3 "$src/tests/view/hostile_client.py" 127.0.0.1 "$port" "$out/hostile.json" > "$out/hostile.log" 2>&1 &
hostile_pid=$!
wait $page_pid || rc_page=$?
wait $fox_pid || rc_fox=$?
wait $hostile_pid || rc_hostile=$?
rc_run=0
wait $run_pid || rc_run=$?
tail -n 3 "$out/run.log"
/usr/bin/python3 - "$out" "$rc_fox" "$rc_hostile" "$rc_page" "$rc_run" <<'PY'
import csv, json, sys
out, rc_fox, rc_hostile, rc_page, rc_run = sys.argv[1], *map(int, sys.argv[2:6])
fails = []
def check(ok, what):
    print(("PASS " if ok else "FAIL ") + what)
    if not ok: fails.append(what)

poses = {(int(r["robot"]), round(float(r["t"]), 2)): (float(r["x"]), float(r["y"]))
         for r in csv.DictReader(open(f"{out}/run/poses.csv"))}
page = json.load(open(f"{out}/page.json"))
s = page["samples"]
# Up to 8 samples a second apart, while the page is connected (a starved
# browser samples slower, and the run's end closes the view).
check(rc_page == 0 and len(s) >= 4, f"the page loaded in headless Chromium ({len(s)} samples; exit {rc_page})")
worst, compared, colour_ok = 0.0, 0, True
for smp in s:
    v = smp["view"]
    for r in smp["robots"]:
        # Where it was drawn, back in metres through the page's own transform.
        x = (r["px"] - v["ox"]) / v["scale"]
        y = (v["oy"] - r["py"]) / v["scale"]
        truth = poses.get((r["id"], round(r["t"], 2)))
        if truth is None: continue
        compared += 1
        worst = max(worst, ((x - truth[0]) ** 2 + (y - truth[1]) ** 2) ** 0.5)
        want = [30, 120, 180] if r["id"] == 0 else [117, 117, 117]
        colour_ok &= all(abs(a - b) <= 8 for a, b in zip(r["rgba"][:3], want))
check(compared >= 3 * len(s) and worst <= 0.05,
      f"every robot drawn within 5 cm of its recorded pose ({compared} compared, worst {100 * worst:.2f} cm)")
check(colour_ok, "each robot's pixel has its colour (leader blue, followers grey)")
if len(s) >= 2:
    fps = (s[-1]["frames"] - s[0]["frames"]) / ((s[-1]["wall"] - s[0]["wall"]) / 1000)
    # Its rate is the machine's as much as the view's: >= 20 a second is
    # bench.view_cpu's figure (q = 8, a quiet machine); here, that it updates.
    check(all(b["frames"] > a["frames"] for a, b in zip(s, s[1:])),
          f"the page updates between every two samples ({fps:.1f} frames a second; "
          f"{[x['frames'] for x in s]})")
    # From the first sample with a chart point: the page can be up before the
    # run's first estimate (the browser starts first; poses come before t = 0).
    c = [x for x in s if x["lastChartTime"] is not None]
    check(len(c) >= 2 and c[-1]["chartPoints"] > c[0]["chartPoints"] and
          c[-1]["lastChartTime"] > c[0]["lastChartTime"] + 3,
          f"the charts move (points {[x['chartPoints'] for x in s]}, t {[x['lastChartTime'] for x in s]})")
    check(s[-1]["processes"] >= 7, f"the health table lists the processes ({s[-1]['processes']})")
errors = [c["text"] for c in page["console"]
          if "error" in c["text"].lower() and "willReadFrequently" not in c["text"] and not c["afterDisconnect"]]
check(not errors, f"no errors on the page's console while connected ({errors[:2]})")

fox = json.load(open(f"{out}/foxglove.json"))
ch = fox["channels"]
expect = {"/scene": "foxglove.SceneUpdate", "/tf": "foxglove.FrameTransforms",
          "/formation/pose": "formation.proto.PoseRec", "/formation/estimate": "formation.proto.EstimateRec",
          "/formation/command": "formation.proto.CommandRec",
          "/formation/observations": "formation.proto.ObservationsRec",
          "/formation/health": "formation.proto.HealthRec", "/formation/leader_input": "formation.proto.LeaderInputRec"}
check(set(ch) == set(expect) and all(ch[t]["schemaName"] == n for t, n in expect.items()),
      f"Foxglove: the channels and their schemas ({sorted(ch)})")
check(rc_fox == 0 and all(c["count"] >= 100 and c["undecodable"] == 0 for c in ch.values()),
      "Foxglove: at least 100 messages decoded on every channel (" +
      ", ".join(f"{t} {c['count']}" for t, c in sorted(ch.items())) + ")")
tf = ch.get("/tf", {}).get("sample") or {}
first = (tf.get("transforms") or [{}])[0]
check(first.get("parent_frame_id", first.get("parentFrameId")) == "world",
      "Foxglove: /tf holds world -> robot<j> transforms")

h = json.load(open(f"{out}/hostile.json"))
st = h.get("statuses", [])
check(rc_hostile == 0 and len(st) >= h.get("sent", 99) and all(x["level"] == 2 for x in st),
      f"hostile: an error status for each bad message ({len(st)} of {h.get('sent')}): " +
      "; ".join(x["message"][:40] for x in st[:4]))
check(not h.get("closed_after_bad_messages", True), "hostile: the connection stays open after bad messages")
check((h.get("big_frame") or {}).get("code") == 1009 or (h.get("big_frame") or {}).get("how") in ("connection ended", "connection reset"),
      f"hostile: a 100 MB frame closes its connection ({h.get('big_frame')})")
check(h.get("never_reads") is not None, f"hostile: a client that never reads is closed ({h.get('never_reads')})")
check(h.get("fresh_served") is True, "hostile: a fresh client is still served")
view_log = open(f"{out}/run/logs/view.log").read()
check("has not read its messages" in view_log, "the view says why it closed the client that does not read")
check(rc_run in (0, 3), f"the run ended (exit {rc_run})")
summary = json.load(open(f"{out}/run/summary.json"))
check(summary.get("processes_failed", 0) in (0, None) and "view" not in json.dumps(summary.get("verdict_reasons", [])),
      f"the view is no part of the run's verdict ({summary.get('verdict')}: {summary.get('verdict_reasons')})")
sys.exit(1 if fails else 0)
PY
