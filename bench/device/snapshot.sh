#!/usr/bin/env bash
# Here (the development machine): the committed HEAD as a small source tarball and a wheel for the GPU
# machine, in .dev/gpu/snap/ (git-ignored through .git/info/exclude), so a device call measures committed
# code whatever the working tree holds. docs/harness.md, "On the GPU machine".
#   usage, from the repository root: bash bench/device/snapshot.sh   (PYTHON: an interpreter with pip, setuptools)
set -euo pipefail
root=$(git rev-parse --show-toplevel)
cd "$root"
grep -qx "/.dev/" .git/info/exclude 2>/dev/null || echo "/.dev/" >> .git/info/exclude
src=$(mktemp -d)
trap 'rm -rf "$src"' EXIT
rm -rf .dev/gpu/snap && mkdir -p .dev/gpu/snap
git archive HEAD | tar x -C "$src"
rm -rf "$src/reports"
git rev-parse --short HEAD > "$src/COMMIT"
(cd "$src" && tar cf - .) | xz -9 > .dev/gpu/snap/src.tar.xz
"${PYTHON:-python3}" -m pip wheel -q --no-deps --no-build-isolation -w .dev/gpu/snap "$src" > /dev/null 2>&1
ls -la .dev/gpu/snap
