#!/usr/bin/env bash
# Prints the Debian packages that hold the shared libraries the given
# executables link directly (their DT_NEEDED entries, located with ldd, then
# dpkg -S), one per line; apt brings in the rest. The runtime image installs
# exactly these instead of a hand-kept list.
# Usage: docker/runtime-packages.sh EXE...
set -euo pipefail
for exe in "$@"; do
  objdump -p "$exe" | awk '/NEEDED/ {print $2}' | while read -r name; do
    ldd "$exe" | awk -v n="$name" '$1 == n && $3 ~ /^\// {print $3}'
  done
done | sort -u | while read -r lib; do
  real=$(readlink -f "$lib")
  found=""
  # usrmerge: dpkg knows /usr/lib/... for what ldd finds in /lib/...
  for f in "$lib" "$real" "/usr$lib" "/usr$real"; do
    if pkg=$(dpkg -S "$f" 2>/dev/null); then found=${pkg%%:*}; break; fi
  done
  [[ -n $found ]] || { echo "runtime-packages: no package holds $lib" >&2; exit 1; }
  echo "$found"
done | sort -u
