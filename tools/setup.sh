#!/usr/bin/env bash
# Make the project venv (.venv) with pinned requirements; skipped when the
# stamp (a hash of the requirements and of this script) says nothing changed.
# With ROS 2 Jazzy from apt sourced (ROS_DISTRO=jazzy), the venv sees the
# system's ROS packages and only the non-ROS extras are installed.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${TDCQP_VENV:-$root/.venv}"
py="${PYTHON:-python3}"
if [ "${ROS_DISTRO:-}" = "jazzy" ] && [ -z "${TDCQP_WHEEL_ROS:-}" ]; then
  flavour=apt; reqs="$root/requirements-extras.txt"
else
  flavour=wheels; reqs="$root/requirements.txt"
fi
key=$(cat "$root/requirements.txt" "$root/requirements-extras.txt" "$root/tools/setup.sh" "$root/tools/fix_venv_cmake.py" | sha256sum | cut -c1-16)
stamp="$venv/.tdcqp-setup-$flavour-$key"
if [ -f "$stamp" ]; then
  echo "setup: up to date ($venv, $flavour)"
  exit 0
fi
start=$(date +%s)
if [ ! -x "$venv/bin/python" ]; then
  if [ "$flavour" = apt ]; then "$py" -m venv --system-site-packages "$venv"; else "$py" -m venv "$venv"; fi
fi
# (this machine's pip config names index folders that may not exist: drop those warnings)
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$reqs" 2>&1 \
  | { grep -v "is ignored: it is neither a file nor a directory" || true; }
[ "${PIPESTATUS[0]}" -eq 0 ] || { echo "setup: pip install failed" >&2; exit 1; }
if [ "$flavour" = wheels ]; then
  "$venv/bin/python" "$root/tools/fix_venv_cmake.py" "$venv"
fi
rm -f "$venv"/.tdcqp-setup-*
touch "$stamp"
echo "setup: $venv ready ($flavour) in $(( $(date +%s) - start )) s"
