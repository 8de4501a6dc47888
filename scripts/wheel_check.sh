#!/usr/bin/env bash
# Install matforge as a user would -- a wheel in a clean virtual environment, no extras -- and run the main
# commands on the bundled example; then the same with [all]. Fails on a missing runtime import.
set -euo pipefail
src="$(cd "$(dirname "$0")/.." && pwd)"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
py="${PY:-python3}"
"$py" -m pip wheel "$src" --no-deps -q -w "$tmp/dist"
wheel="$(ls "$tmp"/dist/matforge-*.whl)"
"$py" -m venv "$tmp/venv"
bin="$tmp/venv/bin"
"$bin/pip" install -q torch==2.13.0   # the CPU build (a plain `torch` pulls a CUDA one)
"$bin/pip" install -q "$wheel"
cd "$tmp"   # away from the source tree: everything must come from the installed package
fail() { echo "wheel check: $*" >&2; exit 1; }

"$bin/matforge" --version
"$bin/python" -m matforge --help >/dev/null
"$bin/matforge" doctor
"$bin/matforge" capture "$src/examples/leather_flash.png" -o plain --size 128 --iterations 5 2>plain.err \
  || { cat plain.err >&2; fail "capture failed without extras"; }
for f in diffuse.png normal_opengl.png height.png gltf/material.gltf manifest.json viewer.html report.html; do
  [ -f "plain/$f" ] || fail "capture without extras did not write $f"
done
[ ! -e plain/usd ] || fail "USD written without usd-core"
grep -q "matforge\[usd\]" plain.err || fail "no note that USD was left out"
set +e
"$bin/matforge" capture "$src/examples/leather_flash.png" -o usd-asked --size 128 --formats usd 2>usd.err
code=$?
set -e
[ "$code" = 2 ] || fail "--formats usd without usd-core exited $code, not 2"
[ "$(wc -l < usd.err)" -le 2 ] && grep -q "matforge\[usd\]" usd.err || { cat usd.err >&2; fail "no one-line error naming the extra"; }
[ ! -e usd-asked ] || fail "a refused capture left a folder"
"$bin/matforge" scan "$src/examples/leather_flash.png" -o scan --tile 0 || fail "scan failed without extras"
[ -f scan/manifest.json ] && [ -f scan/opacity.png ] || fail "scan without extras left no maps"
# the model shipped for back-lit scans is package data too (any image of the scan's size stands in for one)
"$bin/matforge" scan "$src/examples/leather_flash.png" --backlit "$src/examples/leather_flash.png" -o scan-backlit \
  --tile 0 --no-tta || fail "scan --backlit failed from the installed package"
grep -q ship_backlit.safetensors scan-backlit/manifest.json || fail "scan --backlit did not use the shipped back-lit model"
# and so is the model shipped for a told lamp
"$bin/matforge" scan "$src/examples/leather_flash.png" --lamp below -o scan-lamp --tile 0 --no-tta \
  || fail "scan --lamp failed from the installed package"
grep -q ship_lamp.safetensors scan-lamp/manifest.json || fail "scan --lamp did not use the shipped lamp model"

"$bin/pip" install -q "$wheel[all]"
"$bin/python" -m matforge --help >/dev/null
"$bin/matforge" doctor > doctor.txt
grep -q "usd-core  *[0-9]" doctor.txt || { cat doctor.txt >&2; fail "doctor does not see usd-core after [all]"; }
"$bin/matforge" capture "$src/examples/leather_flash.png" -o full --size 128 --iterations 5
[ -f full/usd/material.usda ] || fail "capture with [all] did not write USD"
echo "wheel check: ok (no extras and [all])"
