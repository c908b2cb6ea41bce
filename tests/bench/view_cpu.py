#!/usr/bin/env python3
"""The live view's cost (issue 22's benchmark): the eight-follower wedge (q = 8,
Tc = 10 ms: 100 Hz) in real time, without the view, and with it and a browser
(headless Chromium on its page) and a Foxglove client (Foxglove's own
@foxglove/ws-protocol) connected, the client subscribed as a 3D panel is
(/scene, /tf) or to every channel, and with the view but no client; side by side in one invocation, alternated,
the view's CPU and the estimator's, and the estimator's missed cycles.
Usage: view_cpu.py BIN_DIR SOURCE_DIR OUT_DIR NODE_DIR [REPEATS]"""
import json, os, socket, statistics, subprocess, sys, time, urllib.request

bin_dir, src, out, node_dir = sys.argv[1:5]
repeats = int(sys.argv[5]) if len(sys.argv) > 5 else 2
scenario = f"{src}/deploy/scenarios/wedge8.pbtxt"
env = dict(os.environ, NODE_PATH=f"{node_dir}/node_modules")


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    return s.getsockname()[1]


# none: no view; bare: the view with no client (what taking the run's samples
# from Fast DDS costs it); view3d, viewall: a browser and a Foxglove client.
MODES = {"none": None, "bare": "-", "view3d": "/scene,/tf", "viewall": ""}


def run(mode, i):
    d = f"{out}/{mode}{i}"
    port = free_port()
    cmd = [f"{bin_dir}/formation", "run", scenario, "--time-scale", "1", "--domain", "97", "--out", d]
    topics = MODES[mode]
    if topics is not None:
        cmd += ["--view", str(port)]
    run = subprocess.Popen(cmd, stdout=open(f"{out}/{mode}{i}.log", "w"), stderr=subprocess.STDOUT)
    clients = []
    if topics is not None and topics != "-":
        for _ in range(600):
            try:
                if len(json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/state.json", timeout=1))["robots"]) == 9:
                    break
            except Exception:
                pass
            time.sleep(0.1)
        clients.append(subprocess.Popen(["node", f"{src}/tests/view/page_check.js", f"http://127.0.0.1:{port}/", "9",
                                         "15", f"{d}-page.json", f"{d}-page.png"], env=env,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        clients.append(subprocess.Popen(["node", f"{src}/tests/view/foxglove_client.js", f"ws://127.0.0.1:{port}/",
                                         "1000000000", "25", f"{d}-foxglove.json"] + ([topics] if topics else []), env=env,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    run.wait()
    for c in clients:
        c.wait()
    s = json.load(open(f"{d}/summary.json"))
    wall = s["run_wall_seconds"]
    res = s["resources"]
    row = {"estimator_cpu": res["estimator"]["cpu_seconds_in_run"] / wall,
           "estimator_missed": s["health"]["estimator"]["missed_deadlines"] / s["steps_expected"],
           "view_cpu": res["view"]["cpu_seconds_in_run"] / wall if "view" in res else None}
    if topics is not None and topics != "-":
        fox = json.load(open(f"{d}-foxglove.json"))
        row["foxglove_messages"] = sum(c["count"] for c in fox["channels"].values())
        page = json.load(open(f"{d}-page.json"))["samples"]
        # None: the page did not sample twice (its browser did not start in time: a loaded machine)
        row["page_fps"] = ((page[-1]["frames"] - page[0]["frames"]) / ((page[-1]["wall"] - page[0]["wall"]) / 1000)
                           if len(page) >= 2 else None)
    return row


os.makedirs(out, exist_ok=True)
rows = {m: [] for m in MODES}
for i in range(repeats):
    for mode in MODES:  # alternated: a drift of the machine touches each
        rows[mode].append(run(mode, i))
        print(mode, i, json.dumps(rows[mode][-1]), flush=True)
def med(mode, k):
    xs = [r[k] for r in rows[mode] if r.get(k) is not None]
    return statistics.median(xs) if xs else float("nan")
print(f"view_cpu.py: q = 8 at 100 Hz, real time, {repeats} runs each (medians), 2 vCPUs")
print(f"  no client: formation_view CPU {100 * med('bare', 'view_cpu'):5.1f} % of a core (taking the run's samples: "
      f"9 poses and 8 estimates at 100 Hz, the heartbeats)")
for mode, what in (("view3d", "Foxglove 3D panel (/scene, /tf)"), ("viewall", "Foxglove on every channel")):
    print(f"  with a browser ({med(mode, 'page_fps'):.1f} frames/s, target >= 20) and {what}, "
          f"{med(mode, 'foxglove_messages'):.0f} messages in 25 s:")
    print(f"    formation_view CPU        {100 * med(mode, 'view_cpu'):5.1f} % of a core")
    print(f"    estimator CPU             {100 * med(mode, 'estimator_cpu'):5.1f} %   (without the view "
          f"{100 * med('none', 'estimator_cpu'):.1f} %)")
    print(f"    estimator cycles missed   {100 * med(mode, 'estimator_missed'):5.2f} % (without the view "
          f"{100 * med('none', 'estimator_missed'):.2f} %)")
json.dump(rows, open(f"{out}/view_cpu.json", "w"), indent=1)
