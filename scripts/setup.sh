#!/usr/bin/env bash
# Set up a fresh machine: the virtual environment .venv with the project, and
# for the tests (`setup.sh test`) Debian's headless Chromium, which a test uses
# to check that the meshcat replay HTML really draws the 3D scene.
set -euo pipefail
cd "$(dirname "$0")/.."
extras=""
[ "${1:-}" = "test" ] && extras="[test,cluster]"     # the grid tests run a local Ray cluster
python3 -m venv .venv
.venv/bin/pip install -q -e ".${extras}"
# Byte-compile the project now, as pip does an installed package: where Python may not write its caches
# (PYTHONDONTWRITEBYTECODE, a read-only checkout) every `cli.py` process would otherwise compile ~30 modules (~40 ms).
.venv/bin/python -m compileall -q -j 0 cli.py core learning pipeline scenes tamp >/dev/null
if [ "${1:-}" = "test" ] && ! command -v chromium >/dev/null 2>&1; then
    sudo=""
    [ "$(id -u)" -ne 0 ] && sudo="sudo"
    echo "installing chromium (apt) for the replay test..." >&2
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends chromium >/dev/null
fi
