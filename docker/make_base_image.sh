#!/usr/bin/env bash
# Makes the base image the Dockerfile builds on when no registry is reachable:
# a minimal Debian 12 (debootstrap --variant=minbase bookworm), imported into
# podman as IMAGE (default localhost/formation-base:bookworm). Does nothing when
# the image exists already (the cache within a CI run); FORCE=1 remakes it.
# Usage (root): docker/make_base_image.sh [IMAGE]
set -euo pipefail
image=${1:-localhost/formation-base:bookworm}
mirror=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
here=$(cd "$(dirname "$0")" && pwd)
export CONTAINERS_CONF=${CONTAINERS_CONF:-$here/containers.conf}
if [[ ${FORCE:-} != 1 ]] && podman image exists "$image"; then
  echo "make_base_image: $image exists"
  exit 0
fi
for tool in debootstrap podman; do
  command -v "$tool" >/dev/null || { echo "make_base_image: needs $tool (apt-get install podman runc debootstrap)" >&2; exit 2; }
done
root=$(mktemp -d /tmp/formation-base.XXXXXX)
trap 'rm -rf "$root"' EXIT
echo "make_base_image: debootstrap bookworm into $root (about a minute)"
debootstrap --variant=minbase bookworm "$root" "$mirror" >"$root.log" 2>&1 ||
  { echo "make_base_image: debootstrap failed (log: $root.log)" >&2; tail -5 "$root.log" >&2; exit 1; }
rm -f "$root.log"
# apt inside the image: the same mirror, no recommends, clean lists after install.
cat >"$root/etc/apt/sources.list" <<SOURCES
deb $mirror bookworm main
deb $mirror bookworm-updates main
deb ${DEBIAN_SECURITY_MIRROR:-http://deb.debian.org/debian-security} bookworm-security main
SOURCES
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
tar -C "$root" -c . | podman import - "$image" >/dev/null
echo "make_base_image: $image ($(podman image inspect --format '{{.Size}}' "$image" | awk '{printf "%.0f MB", $1/1e6}'))"
