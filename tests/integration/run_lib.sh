# Sourced by the integration scripts.
#
# formation_run CMD...: runs `formation run` (or a drop-in: netns_run.sh,
# podman_run.sh). A run that ended degraded (exit code 3: its summary.json
# says why in verdict_reasons) is the test's to judge by its own figures, and
# passes on; any other failure ends the test with the run's exit code.
formation_run() {
  local rc=0
  "$@" || rc=$?
  if [[ $rc -eq 3 ]]; then
    echo "(the run ended degraded: see its summary.json verdict_reasons)"
    return 0
  fi
  return "$rc"
}
