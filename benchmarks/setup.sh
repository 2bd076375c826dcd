#!/usr/bin/env bash
# Idempotently install what the benchmarks need. Never fails `make bench`: a missing optional
# dependency makes its benchmark report "skipped" instead.
#   - libblas3, liblapack3 (system BLAS/LAPACK that OpenSeesPy links against)
#   - openseespy (into the project's .venv only)
set -u
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"

have_pkg() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"; }

if command -v dpkg-query >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then
    missing=()
    for p in libblas3 liblapack3; do have_pkg "$p" || missing+=("$p"); done
    if [ "${#missing[@]}" -gt 0 ]; then
        SUDO=""
        if [ "$(id -u)" -ne 0 ]; then
            if command -v sudo >/dev/null 2>&1; then SUDO="sudo -n"; else SUDO="false"; fi
        fi
        echo "setup.sh: installing ${missing[*]}"
        if ! DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q "${missing[@]}"; then
            echo "setup.sh: apt-get install failed; running apt-get update and retrying"
            { DEBIAN_FRONTEND=noninteractive $SUDO apt-get update -q &&
              DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q "${missing[@]}"; } ||
                echo "setup.sh: warning: could not install ${missing[*]}; OpenSeesPy may not load"
        fi
    fi
else
    echo "setup.sh: no apt-get/dpkg here; not installing system BLAS/LAPACK"
fi

if "$PY" -c "import openseespy.opensees" >/dev/null 2>&1; then
    echo "setup.sh: openseespy already importable"
elif "$PY" -m pip install --quiet openseespy &&
        "$PY" -c "import openseespy.opensees" >/dev/null 2>&1; then
    echo "setup.sh: installed openseespy"
else
    echo "setup.sh: warning: OpenSeesPy is not available; its benchmark will be reported as skipped"
fi
exit 0
