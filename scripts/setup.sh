#!/usr/bin/env bash
# Idempotent set-up shared by ./quickstart.sh and ./test.sh: system packages,
# the virtual environment in .venv, and the pinned Python dependencies.
set -euo pipefail
cd "$(dirname "$0")/.."

# open3d links libusb at import time; Debian's minimal images lack it.
need_apt=()
ldconfig -p | grep -q 'libusb-1.0.so.0' || need_apt+=(libusb-1.0-0)
ldconfig -p | grep -q 'libgomp.so.1' || need_apt+=(libgomp1)
ldconfig -p | grep -q 'libEGL.so.1' || need_apt+=(libegl1 libgl1-mesa-dri)
if ((${#need_apt[@]})); then
    echo "setup: installing system packages: ${need_apt[*]}"
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

PY=""
for candidate in python3.11 python3; do
    if command -v "$candidate" >/dev/null && "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
        PY=$candidate; break
    fi
done
[ -n "$PY" ] || { echo "setup: Python 3.11 is required (found: $(python3 --version 2>&1))" >&2; exit 2; }

[ -x .venv/bin/python ] || "$PY" -m venv .venv

# Reinstall only when the declared dependencies change.
stamp=.venv/.affordance-installed
want=$(cat pyproject.toml constraints.txt | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    echo "setup: installing Python dependencies into .venv (pinned by constraints.txt)"
    .venv/bin/python -m pip install -q --disable-pip-version-check -c constraints.txt -e ".[test]" 2>&1 \
        | grep -v "^WARNING: Location .* is ignored" || true
    .venv/bin/python -c 'import torch, sys; sys.exit(0 if "cu" not in torch.__version__ else "setup: a CUDA torch build was installed; expected the CPU wheel")'
    echo "$want" > "$stamp"
fi
