#!/usr/bin/env bash
# The README's worked example: the real motor's step response (tests/data/real-motor/, a third-party
# recording, see its README) taken from identify to design, simulate and gen-firmware.
# Writes everything into build/real-motor/ (or $1) and the tuned loop's figure to docs/real-motor-step.png.
#
#   bash scripts/real_motor_example.sh [OUTDIR]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:-$root/build/real-motor}"
py="${PYTHON:-$([ -x "$root/.venv/bin/python" ] && echo "$root/.venv/bin/python" || echo python3)}"
export PYTHONPATH="$root/host${PYTHONPATH:+:$PYTHONPATH}" MPLBACKEND=Agg
wncs() { "$py" -m wncs "$@"; }
gen_firmware() { "$py" -c 'import sys; from wncs.cli import gen_firmware_main; sys.exit(gen_firmware_main(sys.argv[1:]))' "$@"; }

mkdir -p "$out"
cd "$out"
set -x
wncs identify "$root/tests/data/real-motor/step_pwm255_20ms.csv" --output-units rpm -o plant.json
cat > wncs.toml <<'TOML'
[project]
name = "real-motor"

[plant]
file = "plant.json"      # the identified model (rpm, converted to rps)

[sensor]
slots = 315              # the recording's encoder: 315 counts per revolution
TOML
wncs design --config wncs.toml -o design.json
wncs simulate --design design.json --network p2p --plot step.png
gen_firmware --board uno --role controller --design design.json -o fw/controller
gen_firmware --board uno --role plant --design design.json -o fw/plant
set +x
cp step.png "$root/docs/real-motor-step.png"
echo "example in $out; figure: docs/real-motor-step.png"
