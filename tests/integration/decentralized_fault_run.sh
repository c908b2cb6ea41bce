#!/usr/bin/env bash
# Fault tests of a decentralized run (issue 24): the paper scenario, each
# follower's loop on its own host, over UDPv4 (separate hosts), in real time.
# Usage: decentralized_fault_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
#        leader_input|leader_camera|leader_host|follower_host
#  leader_input:  SIGKILL the leader's host's estimator (u_L) at t = 8 s, restart
#                 it 1 s later: each follower's host holds its robot for the silent
#                 leader input within limits.leader_input_timeout (set to 3 Tc here)
#                 and the robot stands by then, the follower is lost after
#                 lost_timeout (0.25 s), and the formation recovers after the restart.
#  leader_camera: SIGKILL the leader's camera at t = 8 s, restart it 1 s later: the
#                 same, held for the silent leader camera within
#                 limits.leader_camera_timeout (3 Tc here), lost for the camera.
#  leader_host:   SIGKILL the leader's host (its estimator, camera and executor) at
#                 t = 8 s, restart them 1 s later: the same, both holds on, held for
#                 the leader's camera or input, lost for its executor, camera or input.
#  follower_host: SIGKILL follower 2's estimator, executor and camera at
#                 t = 6.5 s, restart them 1 s later: follower 1 keeps formation
#                 meanwhile; follower 2's estimator joins afresh and its robot is
#                 back in formation within 6 s of the restart.
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4 kind=$5
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
case $kind in
  leader_input) kills=(--kill estimator@8+1) holds=(leader_input) ;;
  leader_camera) kills=(--kill vision0@8+1) holds=(leader_camera) ;;
  leader_host) kills=(--kill estimator@8+1 --kill vision0@8+1 --kill executor0@8+1) holds=(leader_input leader_camera) ;;
  follower_host) kills=(--kill estimator2@6.5+1 --kill executor2@6.5+1 --kill vision2@6.5+1) holds=(leader_input) ;;
  *) echo "unknown fault $kind" >&2; exit 2 ;;
esac
# The paper scenario with the case's holds on (off by default): a follower stops within 3 Tc.
scenario=$out/paper_simulation_hold.pbtxt
mkdir -p "$out"
with_leader_holds "$src" "$scenario" "${holds[@]}"
# The launcher's lines kept: they say when each kill was done.
rc=0
formation_run "$bin/formation" run "$scenario" --architecture decentralized \
  --time-scale 1 --domain "$domain" --udp-only --out "$out/run" "${kills[@]}" > "$out/launcher.log" 2>&1 || rc=$?
cat "$out/launcher.log"
[[ $rc -eq 0 ]] || exit "$rc"
# The leader's faults: the record's estimates show the holds.
[[ $kind == follower_host ]] || "$bin/formation" export "$out/run/record.pb" --csv "$out/csv" > /dev/null
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out/run" "$out/launcher.log" "$out/csv" "$kind" "${holds[@]}" <<'PY'
import csv, re, sys
run, launcher_log, exported, kind, streams_held = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5:]
from checks import Checks, formation_error as error_of, last_moving_step, read_poses
check = Checks()
# The paper scenario: limits.lost_timeout defaults to max(10 Tc, 0.25 s); the case's holds set to 3 Tc above.
rho_des, tc, lost_timeout = 0.3, 0.01, 0.25
hold_timeout = 3 * tc
# Planned at 8 s (6.5 s for follower_host); timed from when the launcher did the first kill, which a
# loaded machine delays by its polling period (10 ms) and its stalls (40 ms bursts beside the tests' load).
kills = [float(t) for t in re.findall(r"t = +([0-9.]+) s: killed ", open(launcher_log).read())]
check(len(kills) > 0, f"the launcher did the kills at t = {kills} s")
killed_at = min(kills, default=8.0)
# The kill falls within a step: the hold is the cycle after 3 Tc of silence. A zero command acts
# the step after its cycle, and one this VM stalls (14-17 ms measured by cyclictest) a step or two later.
held_by, stands_by = killed_at + hold_timeout + tc, killed_at + hold_timeout + 2 * tc + 0.02
states = list(csv.DictReader(open(f"{run}/states.csv")))
def formation_error(follower, t0, t1):
    return error_of(states, follower, t0, t1, rho_des)
def in_formation_from(follower, t0, within):
    """The first t in [t0, t0 + within] (0.1 s steps) from which follower's mean |rho - rho_des| over 1 s is under 1 cm."""
    for k in range(round(t0 * 10), round((t0 + within) * 10) + 1):
        e, n = formation_error(follower, k / 10, k / 10 + 1.0)
        if n > 0 and e < 0.01:
            return k / 10
    return None
if kind != "follower_host":
    # What the hold and the loss name (the leader's host: whichever of its streams the cycle finds silent first).
    held_why, why = {"leader_input": ("leader input silent", "leader input silent"),
                     "leader_camera": ("leader camera silent", "camera silent"),
                     "leader_host": ("leader camera silent|leader input silent",
                                     "leader executor silent|camera silent|leader input silent")}[kind]
    poses = read_poses(f"{run}/poses.csv", tc)
    estimates = list(csv.DictReader(open(f"{exported}/estimate.csv")))
    for f in (1, 2):
        log = open(f"{run}/logs/estimator{f}.log").read()
        # Held from the hold that covers held_by: none resumed between it and the loss (a loaded
        # host's gap may have held it just before the kill, and that hold goes on).
        holds = [float(t) for t in re.findall(rf"follower {f} held at t = ([0-9.]+) s \((?:{held_why})", log)]
        resumes = [float(t) for t in re.findall(rf"follower {f} resumes at t = ([0-9.]+) s", log)]
        held = max((t for t in holds if t <= held_by + 1e-9), default=None)
        # A hold not resumed before the kill began within lost_timeout of it (longer is a loss).
        check(held is not None and held > killed_at - lost_timeout
              and not any(held < r <= killed_at + lost_timeout for r in resumes),
              f"follower {f}'s host holds it for the silent leader within 3 Tc "
              + (f"from t = {held} s (killed at {killed_at} s)" if held is not None else "(not logged)"))
        # The record says so too: the follower's host publishes its estimate marked held (the live view shows it).
        held_steps = [float(r["sim_time"]) for r in estimates if r["follower"] == str(f) and r["held"] == "1"
                      and killed_at <= float(r["sim_time"]) <= killed_at + lost_timeout]
        check(len(held_steps) > 0, f"follower {f}'s estimates in the record are marked held for {len(held_steps)} steps "
              + (f"from t = {min(held_steps):.2f} s" if held_steps else "after the kill"))
        last = (last_moving_step(poses.get(f, {}), 800, 900) + 1) * tc
        check(last <= stands_by + 1e-9, f"robot {f} stands from t = {last:.2f} s (at most {stands_by:.2f} s)")
        lost = re.search(rf"follower {f} lost at t = ([0-9.]+) s \(({why})\)", log)
        check(lost is not None and killed_at < float(lost[1]) <= killed_at + lost_timeout + 0.1,
              f"follower {f}'s host marks it lost for the silent leader "
              + (f"at t = {lost[1]} s ({lost[2]}; killed at {killed_at} s)" if lost else "(not logged)"))
        # Judged from when the controller takes it again: a restart beside load takes longer, and
        # the follower stands until its range settles while the leader drives on (0.3-0.7 s). It
        # may then be 0.7 m behind (a camera's restart, 0.7 s to frames, and its settle: 2.4 s
        # stood), which it closes at about 0.2 m/s on the curve: in formation 3.5 s after
        # (measured). With the camera hold on, a loaded host's missed leader frames hold it on its
        # way back too (25 holds in those seconds beside the tests' load, in formation 5 s after):
        # judged by the first second in formation within 8 s; without it, 2-3 s after.
        back = re.search(rf"follower {f} back at t = ([0-9.]+) s", log)
        check(back is not None, f"follower {f} back after the restart" + (f" at t = {back[1]} s" if back else ""))
        takes = re.search(rf"follower {f} range (?:settled|not settled) at t = ([0-9.]+) s", log[back.end():] if back else "")
        check(takes is not None, f"the controller takes follower {f} again" + (f" at t = {takes[1]} s" if takes else ""))
        t_takes = float(takes[1]) if takes else 10.0
        if "leader_camera" in streams_held:
            back_at = in_formation_from(f, t_takes, 8.0)
            check(back_at is not None, f"follower {f} in formation (under 1 cm for 1 s) within 8 s of the "
                  "controller taking it" + (f": from t = {back_at:.1f} s" if back_at is not None else ""))
        else:
            e, n = formation_error(f, t_takes + 2.0, t_takes + 3.0)
            check(n > 0 and e < 0.01, f"follower {f} back in formation 2-3 s after the controller takes it: {e:.4f} m")
else:
    log = open(f"{run}/logs/estimator2.restart1.log").read()  # the restarted process's
    check("joining at t = " in log, "follower 2's restarted estimator joins the run afresh")
    e, n = formation_error(1, 6.5, 9.5)
    check(n > 0 and e < 0.01, f"follower 1 keeps formation while follower 2's host is down: {e:.4f} m ({n} steps)")
    e, n = formation_error(2, 13.0, 14.0)
    check(n > 0 and e < 0.02, f"follower 2 back in formation 6 s after its restart: {e:.4f} m")
check.exit()
PY
