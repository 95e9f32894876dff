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
if [ "${1:-}" = "test" ] && ! command -v chromium >/dev/null 2>&1; then
    sudo=""
    [ "$(id -u)" -ne 0 ] && sudo="sudo"
    echo "installing chromium (apt) for the replay test..." >&2
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends chromium >/dev/null
fi
