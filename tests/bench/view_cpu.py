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
# from Fast DDS costs it); view3d, viewall: a browser and a Foxglove client;
# view3d_early: view3d with the browser launched before the run (a user's
# browser already open: its launch, a few CPU-seconds, not inside the run).
# control: no view in the run, but the same clients, launched as view3d_early's,
# on a second view showing a replay of the round's `none` record on another
# domain (formation play): the clients' load beside the run without the run's
# view, to tell what the view does to the run from what its clients do.
MODES = {"none": None, "bare": "-", "view3d": "/scene,/tf", "viewall": "", "view3d_early": "/scene,/tf",
         "control": "/scene,/tf"}


def run(mode, i):
    d = f"{out}/{mode}{i}"
    port = free_port()
    cmd = [f"{bin_dir}/formation", "run", scenario, "--time-scale", "1", "--domain", "97", "--out", d]
    topics = MODES[mode]
    control = mode == "control"
    if topics is not None and not control:
        cmd += ["--view", str(port)]
    clients, helpers = [], []
    if control:  # the replay's view; played once the page is up
        record = f"{out}/none{i}/record.pb"
        run_id = json.load(open(f"{out}/none{i}/summary.json"))["run_id"]
        helpers.append(subprocess.Popen([f"{bin_dir}/formation", "view", "--run-id", run_id, "--domain", "98",
                                         "--port", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    page = ["node", f"{src}/tests/view/page_check.js", f"http://127.0.0.1:{port}/", "9", "15", f"{d}-page.json",
            f"{d}-page.png"]
    early = mode.endswith("_early") or control
    if early:  # the page retries until the view answers
        clients.append(subprocess.Popen(page, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        time.sleep(8)
    run = subprocess.Popen(cmd, stdout=open(f"{out}/{mode}{i}.log", "w"), stderr=subprocess.STDOUT)
    if control:  # as the run's cycles begin
        time.sleep(3)
        helpers.append(subprocess.Popen([f"{bin_dir}/formation", "play", record, "--domain", "98", "--wait", "10"],
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    if topics is not None and topics != "-":
        for _ in range(600):
            try:
                if len(json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/state.json", timeout=1))["robots"]) == 9:
                    break
            except Exception:
                pass
            time.sleep(0.1)
        if not early:
            clients.append(subprocess.Popen(page, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        clients.append(subprocess.Popen(["node", f"{src}/tests/view/foxglove_client.js", f"ws://127.0.0.1:{port}/",
                                         "1000000000", "25", f"{d}-foxglove.json"] + ([topics] if topics else []), env=env,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    run.wait()
    if control:
        helpers[1].wait()
        helpers[0].send_signal(2)  # the replay's view: SIGINT
        helpers[0].wait()
    clients_cpu = 0.0
    for c in clients:
        # wait4: the client's CPU with its waited-for children (the browser
        # the page check starts and closes), the load it adds beside the run
        _, _, ru = os.wait4(c.pid, 0)
        c.returncode = 0
        clients_cpu += ru.ru_utime + ru.ru_stime
    s = json.load(open(f"{d}/summary.json"))
    wall = s["run_wall_seconds"]
    res = s["resources"]
    row = {"estimator_cpu": res["estimator"]["cpu_seconds_in_run"] / wall,
           "estimator_missed": s["health"]["estimator"]["missed_deadlines"] / s["steps_expected"],
           "view_cpu": res["view"]["cpu_seconds_in_run"] / wall if "view" in res else None,
           "estimator_missed_by_quarter": s["missed_deadlines_by_quarter"]["estimator"]}
    if topics is not None and topics != "-":
        fox = json.load(open(f"{d}-foxglove.json"))
        row["clients_cpu"] = clients_cpu / wall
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
for mode, what in (("view3d", "Foxglove 3D panel (/scene, /tf)"), ("viewall", "Foxglove on every channel"),
                   ("view3d_early", "Foxglove 3D panel, the browser launched before the run"),
                   ("control", "Foxglove 3D panel, launched as view3d_early, on a replay's view (no view in the run)")):
    print(f"  with a browser ({med(mode, 'page_fps'):.1f} frames/s, target >= 20) and {what}, "
          f"{med(mode, 'foxglove_messages'):.0f} messages in 25 s:")
    if mode != "control":
        print(f"    formation_view CPU        {100 * med(mode, 'view_cpu'):5.1f} % of a core")
    print(f"    estimator CPU             {100 * med(mode, 'estimator_cpu'):5.1f} %   (without the view "
          f"{100 * med('none', 'estimator_cpu'):.1f} %)")
    print(f"    estimator cycles missed   {100 * med(mode, 'estimator_missed'):5.2f} % (without the view "
          f"{100 * med('none', 'estimator_missed'):.2f} %, the view alone {100 * med('bare', 'estimator_missed'):.2f} %)")
    print(f"    the clients (browser, Foxglove client) {100 * med(mode, 'clients_cpu'):5.1f} % of a core on the "
          f"run's machine")
json.dump(rows, open(f"{out}/view_cpu.json", "w"), indent=1)
