#!/usr/bin/env bash
# Idempotent set-up on a fresh Debian machine: system libraries for offscreen MuJoCo rendering,
# a virtual environment in .venv, torch (the local CPU wheel, installed first so that nothing pulls
# a CUDA build), then the project with the exact pins of pyproject.toml (the one place for pins), by uv.
#   bash infra/setup.sh        # what `unimo` needs to run
#   bash infra/setup.sh dev    # plus the test and lint tools
set -euo pipefail
cd "$(dirname "$0")/.."
extras=${1:-}

apt_packages=(libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6)
# The dashboard test drives Debian's Chromium (Playwright's own browser download cannot work offline).
[ "$extras" = dev ] && apt_packages+=(chromium)
missing=()
for pkg in "${apt_packages[@]}"; do dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg"); done
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""; [ "$(id -u)" -ne 0 ] && sudo=sudo
  echo "setup: installing ${missing[*]}"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

[ -x .venv/bin/python ] || python3 -m venv .venv
torch_pin=$(grep -oE '"torch==[^"]+"' pyproject.toml | tr -d '"')
if ! .venv/bin/python -c "import sys, torch; sys.exit(torch.__version__.split('+')[0] != '${torch_pin#torch==}')" 2>/dev/null; then
  echo "setup: installing $torch_pin"
  .venv/bin/pip install -q --disable-pip-version-check "$torch_pin"
fi

target="."; [ "$extras" = dev ] && target=".[dev]"
stamp=.venv/.unimo-installed
want="$(sha256sum pyproject.toml | cut -c1-16) $target"
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "setup: installing the project ($target)"
  installer_pin=$(grep -oE '^installer = "[^"]+"' pyproject.toml | cut -d'"' -f2)
  .venv/bin/pip install -q --disable-pip-version-check "$installer_pin"
  # Bytecode at install time, as pip does: these machines set PYTHONDONTWRITEBYTECODE, so without it every
  # process (each Ray worker) compiles its imports afresh, which made the Ray tests twice as slow.
  .venv/bin/uv pip install -q --compile-bytecode --python .venv/bin/python -e "$target"
  echo "$want" > "$stamp"
fi
