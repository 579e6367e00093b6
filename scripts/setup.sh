#!/usr/bin/env bash
# Everything `make repro` and `make test` need on a fresh Debian/Ubuntu machine with
# Python >= 3.11: the system libraries (apt-get, only those missing), then this package
# with its dev and train extras at the exact versions of requirements.lock. Safe to run
# again; `make` runs it only when pyproject.toml, requirements.lock or this file changed.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PY:-python3}"
APT_PACKAGES=(libusb-1.0-0 libgomp1 libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri git)
missing=()
for p in "${APT_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update -qq
    $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
"$PY" -m pip install -q --disable-pip-version-check -c requirements.lock -e '.[dev,train]'
