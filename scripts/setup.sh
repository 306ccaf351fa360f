#!/usr/bin/env bash
# Set up acrobot-mj on a fresh Debian/Ubuntu machine: the OpenGL libraries for offscreen rendering, a virtual X
# server for the viewer and headless Chromium for the test of the HTML report (when run as root and they are
# missing), then a virtual environment in .venv with the package and its test tools, at the exact versions of
# constraints.txt.
# Idempotent: a second run only checks. Used by scripts/run.sh, scripts/test.sh and .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."

GL_PACKAGES=(libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libglx-mesa0 libosmesa6
             # the viewer (acrobot-mj view) under a virtual X server: Xvfb, xauth (xvfb-run), the X11 libraries
             # that GLFW (bundled in the glfw wheel) loads
             xvfb xauth libx11-6 libxrandr2 libxinerama1 libxcursor1 libxi6 libxext6 libxrender1
             # headless Chromium, which opens the reproduction's index.html in tests/test_report_html.py
             chromium)
missing=()
if command -v dpkg-query >/dev/null 2>&1; then
  for p in "${GL_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "ok installed" || missing+=("$p")
  done
fi
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing OpenGL libraries, Xvfb and Chromium: ${missing[*]}" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  else
    echo "setup: warning: missing ${missing[*]} (needed only for videos, the viewer and the browser test); install them with apt-get as root" >&2
  fi
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv" >&2
  "$PY" -m venv .venv
fi
stamp=.venv/.acrobot-mj-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || [ constraints.txt -nt "$stamp" ]; then
  echo "setup: installing acrobot-mj and its dependencies into .venv" >&2
  .venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip >/dev/null
  .venv/bin/python -m pip install -q --disable-pip-version-check -c constraints.txt -e '.[test]'
  touch "$stamp"
fi
