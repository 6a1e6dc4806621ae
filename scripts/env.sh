# Sourced by the run and test scripts: creates the project's virtual environment on
# first use (or when requirements.txt changed), reuses it afterwards, and installs this
# package into it the way `colcon build` installs an ament_python package (console
# scripts under lib/vsa_control, the ament index marker under share/).
# Sets VSA_ROOT, VSA_VENV, VSA_PY and AMENT_PREFIX_PATH.
set -euo pipefail
VSA_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VSA_VENV="${VSA_VENV:-$VSA_ROOT/.venv}"
VSA_PY="$VSA_VENV/bin/python"

_vsa_base_python() {
  for cand in python3.11 python3.12 python3.13 python3; do
    if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys, venv; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
      echo "$cand"; return 0
    fi
  done
  echo "vsa_control needs Python 3.11 or newer with the venv module (Debian/Ubuntu: apt-get install python3-venv)" >&2
  return 1
}

_vsa_req_hash="$(sha256sum "$VSA_ROOT/requirements.txt" | cut -c1-16)"
if [ ! -x "$VSA_PY" ] || [ "$(cat "$VSA_VENV/.vsa_requirements" 2>/dev/null)" != "$_vsa_req_hash" ]; then
  echo "[env] preparing the virtual environment in $VSA_VENV (first use or new requirements)" >&2
  _py="$(_vsa_base_python)"
  "$_py" -m venv "$VSA_VENV"
  "$VSA_PY" -m pip install --quiet --upgrade pip >&2
  "$VSA_PY" -m pip install --quiet -r "$VSA_ROOT/requirements.txt" >&2
  echo "$_vsa_req_hash" > "$VSA_VENV/.vsa_requirements"
fi

# colcon-style install of the package itself (fast; done every time so it never goes stale)
(
  cd "$VSA_ROOT"
  "$VSA_PY" setup.py --quiet build --build-base "$VSA_VENV/.vsa_build" \
    install --prefix "$VSA_VENV" --single-version-externally-managed \
    --record "$VSA_VENV/.vsa_install_record" >/dev/null 2>"$VSA_VENV/.vsa_install.log" \
    || { cat "$VSA_VENV/.vsa_install.log" >&2; exit 1; }
  rm -rf "$VSA_ROOT/vsa_control.egg-info"
)
export AMENT_PREFIX_PATH="$VSA_VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# compile the control step's and the delay compensation's numba kernels once now (or load
# them from numba's cache), for the checkout's copy and the installed one: a cold compile
# takes 20-40 s, which no node should pay at start-up
for _vsa_where in "$VSA_ROOT" /; do
  (cd "$_vsa_where" && PYTHONPATH="$([ "$_vsa_where" = / ] || echo "$VSA_ROOT")" "$VSA_PY" -c \
    'from vsa_controller.config import build; from vsa_controller.delay import DelayCompensator
from vsa_controller.lean_step import LeanStep
c, g = build({}); c.warm_up(); DelayCompensator(c).warm_up(g); LeanStep.warm_up(c, g, DelayCompensator(c))') >/dev/null 2>&1 \
    || echo "[env] warning: could not warm up the compiled control step in $_vsa_where" >&2
done
export VSA_ROOT VSA_VENV VSA_PY
