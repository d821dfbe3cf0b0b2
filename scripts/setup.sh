#!/usr/bin/env bash
# One-step set-up on a fresh machine: Python 3.12, uv, system libraries, and the project's environment.
# Safe to run again: every step is skipped when already done. Used by the README's two commands and by CI.
set -euo pipefail
cd "$(dirname "$0")/.."

log() { printf '[setup] %s\n' "$*" >&2; }

# 1. System packages (headless MuJoCo rendering, video decoding, the browser for viewer tests).
need_pkgs=()
have_lib() { ldconfig -p 2>/dev/null | grep -q "$1"; }
have_lib libEGL.so.1 || need_pkgs+=(libegl1)
have_lib libEGL_mesa.so.0 || need_pkgs+=(libegl-mesa0 libgl1-mesa-dri)
have_lib libOSMesa.so || need_pkgs+=(libosmesa6)
command -v ffmpeg >/dev/null || need_pkgs+=(ffmpeg)
command -v chromium >/dev/null || need_pkgs+=(chromium)
if [ ${#need_pkgs[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    log "installing system packages: ${need_pkgs[*]}"
    apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
  elif command -v sudo >/dev/null && sudo -n true 2>/dev/null && command -v apt-get >/dev/null; then
    log "installing system packages with sudo: ${need_pkgs[*]}"
    sudo apt-get update -qq >/dev/null && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
  else
    log "missing system packages (${need_pkgs[*]}); install them with your package manager if rendering or video fails"
  fi
fi

# 2. Python 3.12 (pyenv honours .python-version; otherwise look on PATH).
PY=""
for cand in python3.12 "$(command -v pyenv >/dev/null && pyenv which python3.12 2>/dev/null || true)" python3 python; do
  [ -n "$cand" ] || continue
  if command -v "$cand" >/dev/null && "$cand" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' 2>/dev/null; then
    PY=$(command -v "$cand"); break
  fi
done
if [ -z "$PY" ]; then
  log "Python 3.12 not found; install it (e.g. 'pyenv install 3.12' or your distribution's python3.12) and rerun"
  exit 1
fi

# 3. uv (installed into that Python when absent).
if ! "$PY" -m uv --version >/dev/null 2>&1; then
  log "installing uv into $PY"
  "$PY" -m pip install --quiet uv
fi

# 4. The environment (versions pinned in pyproject.toml; uv.lock is local only, never committed), compiled
# to bytecode: where PYTHONDONTWRITEBYTECODE is set nothing is ever cached, and every process that imports
# torch and robosuite would compile them again (about 5 s each: every `steer` command, every eval worker).
log "syncing the environment (.venv)"
"$PY" -m uv sync --quiet --compile-bytecode --python "$PY"
