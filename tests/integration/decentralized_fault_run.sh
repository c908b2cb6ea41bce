#!/usr/bin/env bash
# Fault tests of a decentralized run (issue 24): the paper scenario, each
# follower's loop on its own host, over UDPv4 (separate hosts), in real time.
# Usage: decentralized_fault_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR leader_input|leader_host|follower_host
#  leader_input:  SIGKILL the leader's host's estimator (u_L) at t = 8 s, restart
#                 it 1 s later: each follower's host holds its robot for the silent
#                 leader input within limits.leader_input_timeout (set to 3 Tc here)
#                 and the robot stands by then, the follower is lost after
#                 lost_timeout (0.25 s), and the formation recovers after the restart.
#  leader_host:   SIGKILL the leader's host (its estimator, camera and executor) at
#                 t = 8 s, restart them 1 s later: the same, held for the leader's
#                 input, lost for its executor, camera or input.
#  follower_host: SIGKILL follower 2's estimator, executor and camera at
#                 t = 6.5 s, restart them 1 s later: follower 1 keeps formation
#                 meanwhile; follower 2's estimator joins afresh and its robot is
#                 back in formation within 6 s of the restart.
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4 kind=$5
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
case $kind in
  leader_input) kills=(--kill estimator@8+1) ;;
  leader_host) kills=(--kill estimator@8+1 --kill vision0@8+1 --kill executor0@8+1) ;;
  follower_host) kills=(--kill estimator2@6.5+1 --kill executor2@6.5+1 --kill vision2@6.5+1) ;;
  *) echo "unknown fault $kind" >&2; exit 2 ;;
esac
# The paper scenario with the leader-input hold on (off by default): a follower stops within 3 Tc.
scenario=$out/paper_simulation_hold.pbtxt
mkdir -p "$out"
with_leader_input_hold "$src" "$scenario"
formation_run "$bin/formation" run "$scenario" --architecture decentralized \
  --time-scale 1 --domain "$domain" --udp-only --out "$out/run" "${kills[@]}"
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out/run" "$kind" <<'PY'
import csv, re, sys
run, kind = sys.argv[1], sys.argv[2]
# The paper scenario: limits.lost_timeout defaults to max(10 Tc, 0.25 s); its leader_input_timeout set to 3 Tc above.
rho_des, tc, lost_timeout = 0.3, 0.01, 0.25
hold_timeout = 3 * tc
# The kill at 8 s falls within a step: the hold is the cycle after 3 Tc of silence. A zero command
# acts the step after its cycle, and one this VM stalls (14-17 ms measured by cyclictest) a step or two later.
held_by, stands_by = 8.0 + hold_timeout + tc, 8.0 + hold_timeout + 2 * tc + 0.02
states = list(csv.DictReader(open(f"{run}/states.csv")))
from checks import Checks, formation_error as error_of, last_moving_step, read_poses
check = Checks()
def formation_error(follower, t0, t1):
    return error_of(states, follower, t0, t1, rho_des)
if kind in ("leader_input", "leader_host"):
    why = "leader input silent" if kind == "leader_input" else "leader executor silent|camera silent|leader input silent"
    poses = read_poses(f"{run}/poses.csv", tc)
    for f in (1, 2):
        log = open(f"{run}/logs/estimator{f}.log").read()
        # Held from the hold that covers held_by: none resumed between it and the loss (a loaded
        # host's gap may have held it just before the kill, and that hold goes on).
        holds = [float(t) for t in re.findall(rf"follower {f} held at t = ([0-9.]+) s \(leader input silent", log)]
        resumes = [float(t) for t in re.findall(rf"follower {f} resumes at t = ([0-9.]+) s", log)]
        held = max((t for t in holds if t <= held_by + 1e-9), default=None)
        check(held is not None and held > 8.0 - hold_timeout - tc
              and not any(held < r <= 8.0 + lost_timeout for r in resumes),
              f"follower {f}'s host holds it for the silent leader within 3 Tc "
              + (f"from t = {held} s (killed at 8 s)" if held is not None else "(not logged)"))
        last = (last_moving_step(poses.get(f, {}), 800, 900) + 1) * tc
        check(last <= stands_by + 1e-9, f"robot {f} stands from t = {last:.2f} s (at most {stands_by:.2f} s)")
        lost = re.search(rf"follower {f} lost at t = ([0-9.]+) s \(({why})\)", log)
        check(lost is not None and 8.0 < float(lost[1]) <= 8.0 + lost_timeout + 0.1,
              f"follower {f}'s host marks it lost for the silent leader "
              + (f"at t = {lost[1]} s ({lost[2]}; killed at 8 s)" if lost else "(not logged)"))
        # Judged from when the controller takes it again: a restart beside load takes longer, and
        # the follower stands until its range settles while the leader drives on (0.3-0.6 s).
        back = re.search(rf"follower {f} back at t = ([0-9.]+) s", log)
        check(back is not None, f"follower {f} back after the restart" + (f" at t = {back[1]} s" if back else ""))
        takes = re.search(rf"follower {f} range (?:settled|not settled) at t = ([0-9.]+) s", log[back.end():] if back else "")
        check(takes is not None, f"the controller takes follower {f} again" + (f" at t = {takes[1]} s" if takes else ""))
        t_takes = float(takes[1]) if takes else 10.0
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
