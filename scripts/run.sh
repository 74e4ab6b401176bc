#!/usr/bin/env bash
# The main job on the built-in defaults (the thesis motor): set up, design,
# and generate every firmware project into build/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH"
mkdir -p build
wncs design -o build/design.json
for board in due uno pico esp32; do
  for role in plant controller wired echo-master echo-slave ident hc05-at; do
    gen-firmware --board "$board" --role "$role" --design build/design.json -o "build/firmware/$board-$role" --report
  done
done
echo "run: projects in build/firmware/ (flash a C one with: cd build/firmware/due-controller && pio run -t upload; a MicroPython one as its README says, with mpremote)"
