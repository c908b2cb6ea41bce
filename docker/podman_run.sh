#!/usr/bin/env bash
# A scenario as one container per robot (docker/make_compose.sh) with rootful
# podman and podman-compose on this machine: the base image made locally
# (docker/make_base_image.sh, cached), the image built from the sources
# (docker/Dockerfile, layers cached), the robots started on their own network,
# the leader's outputs in OUT. Containers and network are removed
# on exit, also on failure or Ctrl-C.
#
# Usage (root): docker/podman_run.sh SCENARIO --out OUT [formation run options...]
#   (a drop-in for `formation run SCENARIO --out OUT ...`, e.g. --time-scale 1 --domain 7)
#   FORMATION_IMAGE  the image (default localhost/formation:latest)
#   FORMATION_BASE   the base image (default localhost/formation-base:bookworm)
#   BUILD=0          use FORMATION_IMAGE as it is (no podman build)
set -euo pipefail
if (($# < 1)); then
  echo "usage: $0 SCENARIO --out OUT [formation run options...]" >&2
  exit 2
fi
scenario=$(readlink -f "$1")
shift
out="" args=()
while (($#)); do
  if [[ $1 == --out ]]; then out=$2; shift 2; else args+=("$1"); shift; fi
done
[[ -n $out ]] || { echo "$0: --out OUT is required" >&2; exit 2; }
[[ -f $scenario ]] || { echo "$0: no scenario file $scenario" >&2; exit 2; }
[[ $(id -u) -eq 0 ]] || { echo "$0: needs root (rootful podman)" >&2; exit 2; }
for tool in podman podman-compose runc; do
  command -v "$tool" >/dev/null || { echo "$0: needs $tool (deploy/install-deps.sh)" >&2; exit 2; }
done
here=$(cd "$(dirname "$0")" && pwd)
src=$(dirname "$here")
export CONTAINERS_CONF=${CONTAINERS_CONF:-$here/containers.conf}
image=${FORMATION_IMAGE:-localhost/formation:latest}
base=${FORMATION_BASE:-localhost/formation-base:bookworm}
mkdir -p "$out/hosts"
out=$(readlink -f "$out")

if [[ ${BUILD:-1} != 0 ]]; then
  bash "$here/make_base_image.sh" "$base"
  echo "podman_run: building $image (log: $out/image-build.log)"
  start=$SECONDS
  podman build --network=host --build-arg BASE="$base" -f "$here/Dockerfile" -t "$image" "$src" \
    >"$out/image-build.log" 2>&1 || { echo "$0: image build failed" >&2; tail -20 "$out/image-build.log" >&2; exit 1; }
  echo "podman_run: image built in $((SECONDS - start)) s ($(podman image inspect --format '{{.Size}}' "$image" | awk '{printf "%.0f MB", $1/1e6}'))"
fi

# The scenario's robots, asked of the image's own formation.
q=$(podman run --rm -v "$(dirname "$scenario")":/s:ro "$image" check "/s/$(basename "$scenario")" --followers)
project=fm$(($$ % 100000))
compose=$out/compose.yaml
# Each robot's own output directory (nothing shared between them but the network).
for ((j = 1; j <= q; j++)); do mkdir -p "$out/hosts/robot$j"; done
bash "$here/make_compose.sh" "$q" >"$compose"
export FORMATION_IMAGE=$image FORMATION_SCENARIOS=$(dirname "$scenario") FORMATION_SCENARIO=$(basename "$scenario")
export FORMATION_OUT=$out FORMATION_RUN_ARGS="${args[*]}"
compose_cmd=(podman-compose -p "$project" -f "$compose")
cleanup() {
  for ((j = 0; j <= q; j++)); do
    name=$([[ $j == 0 ]] && echo leader || echo "follower$j")
    podman logs "${project}_${name}_1" >"$out/hosts/$name.console.log" 2>&1 || true
  done
  "${compose_cmd[@]}" down -v >"$out/compose-down.log" 2>&1 || true
  # podman-compose 1.0 leaves the project's network behind.
  podman network rm -f "${project}_robots" >>"$out/compose-down.log" 2>&1 || true
}
trap cleanup EXIT
trap 'exit 130' INT TERM
echo "podman_run: $((q + 1)) robot containers (project $project): $compose"
"${compose_cmd[@]}" up -d >"$out/compose-up.log" 2>&1 || { echo "$0: compose up failed" >&2; cat "$out/compose-up.log" >&2; exit 1; }
# The run ends when the leader's launcher does; its exit code is the run's.
podman logs -f "${project}_leader_1" &
rc=$(podman wait "${project}_leader_1")
wait || true
for ((j = 1; j <= q; j++)); do
  frc=$(podman wait "${project}_follower${j}_1")
  [[ $frc == 0 ]] || { echo "$0: follower $j's launcher exited with $frc (see $out/hosts/follower$j.console.log)" >&2; [[ $rc != 0 ]] || rc=1; }
done
exit "$rc"
