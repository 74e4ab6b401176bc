#!/usr/bin/env bash
# Install everything wncs and its tests need on a fresh Debian/Ubuntu machine:
# the Debian toolchains (avr-gcc + the real Arduino AVR core, arm-none-eabi-gcc,
# simavr) and a Python virtual environment in .venv with wncs installed.
# Idempotent: a second run installs nothing new.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PKGS="gcc-avr avr-libc binutils-avr arduino-core-avr gcc-arm-none-eabi binutils-arm-none-eabi libnewlib-arm-none-eabi simavr libsimavr-dev libelf-dev pkg-config gcc make"
missing=""
for p in $APT_PKGS; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  if command -v apt-get >/dev/null 2>&1; then
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    echo "setup: installing Debian packages:$missing"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null
  else
    echo "setup: warning: no apt-get; install$missing by hand for the firmware build tests" >&2
  fi
fi

PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip "setuptools>=77" wheel >/dev/null
.venv/bin/python -m pip install -q -e ".[test,bench]"
echo "setup: ok (activate with: source .venv/bin/activate)"
