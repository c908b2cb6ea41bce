#!/usr/bin/env bash
# Installs the view tests' npm clients (package-lock.json: exact versions) into
# DIR, once: again only when the lock file changed. Needs the npm registry.
# Usage: setup.sh DIR
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
dir=$1
mkdir -p "$dir"
if [[ -d $dir/node_modules ]] && cmp -s "$here/package-lock.json" "$dir/package-lock.json"; then
  echo "view tests: npm clients already in $dir"
  exit 0
fi
command -v npm > /dev/null || { echo "view tests: npm is not installed (bash deploy/install-deps.sh installs it)" >&2; exit 1; }
cp "$here/package.json" "$here/package-lock.json" "$dir/"
cd "$dir"
npm ci --no-audit --no-fund --loglevel=error
echo "view tests: installed $(node -p 'Object.keys(require("./package.json").dependencies).join(", ")') into $dir"
