#!/usr/bin/env bash
# Fault tests on the paper scenario (q = 2), processes over UDPv4 (separate hosts),
# in real time (rediscovery after a restart takes wall time), on the paper
# scenario's first 20 s (every check reads t <= 14 s).
# Usage: fault_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR follower|executor|estimator
#  follower:  SIGKILL follower 2's executor and camera at t = 6.5 s, restart them
#             1 s later: follower 1 keeps formation meanwhile; follower 2 is back
#             in formation within 6 s of the restart (its robot resumes where it
#             stopped, and catches up at its base's 0.7 m/s).
#  executor:  the same with follower 2's executor alone (its camera keeps
#             seeing): the estimator marks it lost for its silent executor.
#             Both: the range follower 2 is re-initialised with is within 3 cm of the truth.
#  estimator: SIGKILL the estimator/controller at t = 8 s, restart it 1 s later:
#             every robot stops within the watchdog timeout (3 Tc), from the true
#             poses; after the restart the formation recovers.
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4 kind=$5
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
mkdir -p "$out"
paper_first "$src" "$out/paper_20s.pbtxt" 20.0
case $kind in
  follower) kills=(--kill executor2@6.5+1 --kill vision2@6.5+1) ;;
  executor) kills=(--kill executor2@6.5+1) ;;
  estimator) kills=(--kill estimator@8+1) ;;
  *) echo "unknown fault $kind" >&2; exit 2 ;;
esac
formation_run "$bin/formation" run "$out/paper_20s.pbtxt" --time-scale 1 --domain "$domain" --udp-only \
  --out "$out/run" "${kills[@]}"
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out/run" "$kind" <<'PY'
import csv, re, sys
run, kind = sys.argv[1], sys.argv[2]
tc, rho_des, timeout = 0.01, 0.3, 0.03  # the paper scenario; command_timeout defaults to 3 tc
states = list(csv.DictReader(open(f"{run}/states.csv")))
from checks import Checks, formation_error as error_of, last_moving_step, read_poses
check = Checks()
def formation_error(follower, t0, t1):
    return error_of(states, follower, t0, t1, rho_des)
if kind in ("follower", "executor"):
    log = open(f"{run}/logs/estimator.log").read()
    reason = "executor silent"  # its poses stop (with its camera killed too, that is seen first)
    check(f"follower 2 lost" in log and reason in log, f"the estimator marks follower 2 lost ({reason})")
    # Its filter redid the steps since the executor's last pose with the robot
    # standing: the range it is re-initialised with is the true one, not the
    # leader's travel over lost_timeout (8 cm) short of it.
    back = re.search(r"follower 2 back .*range kept at ([0-9.]+) m, true ([0-9.]+) m", log)
    check(back is not None and abs(float(back[1]) - float(back[2])) < 0.03,
          "follower 2 re-initialised with its range within 3 cm of the truth: "
          + (f"{back[1]} m, true {back[2]} m" if back else "no re-initialisation logged"))
    e, n = formation_error(1, 6.5, 9.5)
    check(n > 0 and e < 0.01, f"follower 1 keeps formation while follower 2 is down: {e:.4f} m ({n} steps)")
    # Standing while down and while its range settles (about 1 s), it falls
    # about 0.6 m behind the leader (0.3 m/s); a 0.7 m/s base (the scenario's
    # limits) closes that at 0.2-0.4 m/s: back within 6 s of its restart.
    e, n = formation_error(2, 13.0, 14.0)
    check(n > 0 and e < 0.02, f"follower 2 back in formation 6 s after its restart: {e:.4f} m")
else:
    poses = read_poses(f"{run}/poses.csv", tc)
    kill_step, restart_step = round(8.0 / tc), round(9.0 / tc)
    limit = kill_step + round(timeout / tc) + 2  # the last command's period, the timeout, one step of slack
    for robot in sorted(poses):
        last = last_moving_step(poses[robot], kill_step, restart_step)
        check(last <= limit, f"robot {robot} stopped {(last + 1 - kill_step) * tc:.2f} s after the estimator died "
                             f"(watchdog {timeout} s)")
    for f in (1, 2):
        e, n = formation_error(f, 11.0, 12.0)
        check(n > 0 and e < 0.01, f"follower {f} back in formation after the restart: {e:.4f} m")
check.exit()
PY
