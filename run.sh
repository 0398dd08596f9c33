#!/usr/bin/env bash
# Set up (or refresh) the local .venv and run one job: `./run.sh demo`, `./run.sh test`, or `./run.sh ocular ARGS`.
# Installs the apt packages open3d and graphviz need when run as root, else names them and stops.
set -euo pipefail
here=$PWD   # the caller's directory: demo and ocular run there, so relative paths in ARGS mean what they say
cd "$(dirname "$0")"
root=$PWD
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   # DDS discovery never leaves loopback here
export PIP_DISABLE_PIP_VERSION_CHECK=1

job="${1:-}"
[ -n "$job" ] && shift || true
case "$job" in
  demo|test|ocular) ;;
  *) echo "usage: ./run.sh demo [ARGS] | ./run.sh test [PYTEST ARGS] | ./run.sh ocular ARGS" >&2; exit 2 ;;
esac

# --- system packages: Open3D's native library links libusb, EGL/GL, X11 and OpenMP; graphviz renders trees ---
missing=()
for pkg in libusb-1.0-0 libegl1 libgl1 libx11-6 libgomp1; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q 'install ok installed' || missing+=("$pkg")
done
command -v dot >/dev/null 2>&1 || missing+=(graphviz)
"${PYTHON:-python3}" -c 'import ensurepip' 2>/dev/null || missing+=(python3-venv)
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "[setup] installing system packages: ${missing[*]}"
    apt-get update -qq >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
  else
    echo "[setup] missing system packages: ${missing[*]}" >&2
    echo "[setup] install them first, e.g.: sudo apt-get install -y ${missing[*]}" >&2
    exit 1
  fi
fi

# --- Python environment: .venv with the package (editable) and everything the tests need ---
PY="${PYTHON:-python3}"
if ! "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
  echo "[setup] $PY is older than Python 3.11; set PYTHON=/path/to/python3.11" >&2; exit 1
fi
if ! .venv/bin/python -m pip --version >/dev/null 2>&1; then   # also repairs a half-created .venv
  echo "[setup] creating .venv"
  rm -rf .venv
  "$PY" -m venv .venv
fi
quiet_pip() {  # pip, minus its notices about this machine's unused local indexes and packages not there to uninstall
  local log rc=0
  log=$(mktemp)
  .venv/bin/python -m pip "$@" >"$log" 2>&1 || rc=$?
  grep -v -e "is ignored: it is neither a file nor a directory" -e "as it is not installed" "$log" || true
  rm -f "$log"
  return "$rc"
}
plain_opencv() {  # OpenCV's plain build in the .venv: it and the contrib one setup.py names both install cv2
  compgen -G ".venv/lib/python*/site-packages/opencv_python_headless-*.dist-info" >/dev/null
}
if plain_opencv; then
  # the plain build goes only once the contrib wheel is here: offline, the .venv keeps a working cv2
  wheels=$(mktemp -d)
  if quiet_pip download -q --no-deps -d "$wheels" "opencv-contrib-python-headless>=4.8"; then
    echo "[setup] OpenCV's plain build makes way for its contrib build (the TEBLID descriptor)"
    quiet_pip uninstall -q -y opencv-python-headless opencv-contrib-python-headless
    quiet_pip install -q --no-deps "$wheels"/opencv_contrib_python_headless-*.whl
  else
    echo "[setup] could not fetch OpenCV's contrib build: the plain one stays (orb.descriptor: teblid cannot run)" >&2
  fi
  rm -rf "$wheels"
fi
stamp=.venv/.ocular-installed
want="$(cat setup.py | sha1sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[setup] installing ocular_skill and its dependencies into .venv (first run takes a few minutes)"
  quiet_pip install -q --upgrade pip
  rm -rf .venv/opencv-contrib   # where earlier versions kept the contrib build beside the plain one
  quiet_pip install -q -e '.[ros,test]'
  echo "$want" > "$stamp"
fi

case "$job" in
  demo) cd "$here" && exec "$root/.venv/bin/ocular" demo "$@" ;;
  ocular) cd "$here" && exec "$root/.venv/bin/ocular" "$@" ;;
  test)
    .venv/bin/ruff check ocular_skill tests benchmarks scripts launch
    .venv/bin/mypy   # configuration in pyproject.toml: the whole ocular_skill package
    exec .venv/bin/python -m pytest -q "$@" ;;
esac
