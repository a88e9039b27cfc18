#!/usr/bin/env bash
# Install what demcal needs from Debian when it is missing: LIGGGHTS, YADE, Python's venv module, Mesa's
# EGL (off-screen 3-D renders in reports) and Chromium (the test suite looks at the report page with it).
# As root it installs; otherwise it stops and prints the exact command to run.
set -euo pipefail

need=()
command -v liggghts >/dev/null 2>&1 || need+=(liggghts)
ls /usr/lib/*/yade-double/py/yade/__init__.py >/dev/null 2>&1 || need+=(yade)
command -v stdbuf >/dev/null 2>&1 || need+=(coreutils)
"${PYTHON:-python3}" -c "import ensurepip, venv" >/dev/null 2>&1 || need+=(python3-venv)
ldconfig -p | grep -q libEGL_mesa.so.0 || need+=(libegl1 libegl-mesa0 libgl1-mesa-dri)
command -v chromium >/dev/null 2>&1 || need+=(chromium)

if [ ${#need[@]} -eq 0 ]; then
    exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "demcal needs these Debian packages: ${need[*]}" >&2
    echo "run:  sudo apt-get update && sudo apt-get install -y ${need[*]}" >&2
    exit 1
fi
echo "installing ${need[*]} (apt-get, about 2 minutes)"
apt-get update -qq
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
