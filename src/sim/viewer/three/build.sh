#!/usr/bin/env bash
# Rebuilds three-bundle.js, the one-file three.js the viewer inlines to draw skinned glTF
# characters (src/sim/viewer/mod.rs includes it). Needs node and npm; run from anywhere:
#   src/sim/viewer/three/build.sh
# The versions are pinned in package.json and package-lock.json; the output is committed so
# building footfall needs neither node nor the network.
set -euo pipefail
cd "$(dirname "$0")"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cp package.json package-lock.json entry.js "$work"
(cd "$work" && npm ci --silent && ./node_modules/.bin/esbuild entry.js --bundle --minify \
  --format=iife --global-name=FFThree --legal-comments=inline --target=es2020 \
  --outfile=three-bundle.js)
if grep -q '</' "$work/three-bundle.js"; then
  echo "three-bundle.js holds '</': it cannot be inlined into a <script>" >&2
  exit 1
fi
cp "$work/three-bundle.js" three-bundle.js
echo "wrote $(pwd)/three-bundle.js ($(wc -c < three-bundle.js) bytes)"
