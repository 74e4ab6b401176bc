"""The MicroPython motor nodes fail safe: the generated project, as a board runs it (main.run()), on the
project's machine shims in the MicroPython VM.

Each case runs a plant (or wired) node with its motor turning under control, then one of:

* ``interrupt``: a KeyboardInterrupt out of loop() (what mpremote sends when it connects, or Ctrl-C);
* ``uart``: the link UART raises OSError (a failing driver);
* ``starved``: loop() goes on but the tick timer stops firing (a soft timer held back behind a blocking
  call): the ticks_ms failsafe stops the motor, and the hardware watchdog, fed by the control path
  only, is left unfed and would reset the board;
* ``encoder``: the encoder's edges stop (a cut wire): the interlock latches a stall;
* ``blocked_log``: from 1 s to 1.5 s the REPL's stdout takes no byte (a host that stopped reading: the
  select shim's POLLOUT): the node keeps its period, drops the log lines meanwhile and counts them.

and checks the PWM (machine.PWM.duty_u16) afterwards.
"""

from __future__ import annotations

import json
import subprocess

import pytest

from wncs.assets import mpy_host_dir
from wncs.design.pipeline import thesis_design
from wncs.firmware.project import generate
from wncs.firmware.request import GenOptions
from wncs.sim.mpy_node import micropython_command


def _vm(vm="unix"):
    try:
        return micropython_command(vm)
    except Exception:
        return None


needs_vm = pytest.mark.skipif(_vm() is None, reason="needs the MicroPython unix port (scripts/setup.sh)")

#: the driver, run by the VM with the project and the shims on sys.path: a control frame answers every
#: sensor frame (duty 3000/4095), 20 encoder edges per tick (the motor at 50 rps), then the case
_DRIVER = r"""
import sys
sys.path.insert(0, SHIMS)
sys.path.insert(1, PROJECT + "/lib")
sys.path.insert(1, PROJECT)
import machine
import select
import time
import main
import wncs_board
import wncs_protocol as P

state = {"n": 0, "seq": 0, "ticks": 0, "max_duty": 0, "stop_at": -1, "frames": 0, "blocked_ticks": 0}
frame = bytearray(P.CONTROL_FRAME_LEN)
real_loop = main.loop


def tick(edges):
    pin = machine._pins.get(wncs_board._enc.ident) if wncs_board._enc is not None else None
    for i in range(edges if pin is not None else 0):
        time.US[0] = ((i + 1) * 20000) // edges - 20000
        pin.handler(pin)
    time.US[0] = 0
    for t in machine._timers:
        if t.callback is not None:
            t.callback(t)


def driven_loop():
    n = state["n"]
    state["n"] = n + 1
    time.NOW[0] += 1                       # one loop() per ms
    u = machine._uarts.get(wncs_board.LINK_UART)
    ticking = not (CASE == "starved" and n >= 1000)
    blocked = CASE == "blocked_log" and 1000 <= n < 1500
    select.WRITABLE[0] = not blocked
    if time.NOW[0] % 20 == 0 and ticking:
        tick(0 if (CASE == "encoder" and n >= 1000) else 20)
        state["ticks"] += 1
        state["blocked_ticks"] += 1 if blocked else 0
    if u is not None and time.NOW[0] % 20 == 5 and state["ticks"] and ticking:
        state["seq"] = (state["seq"] + 1) & 0xFF
        P.encode_control(frame, state["seq"], (state["ticks"] - 1) & 0xFF, 3000)
        u.push(frame)
    if u is not None and u.tx_pending():
        state["frames"] += len(u.take()[1])
    if n == 1000:
        if CASE == "interrupt":
            raise KeyboardInterrupt
        if CASE == "uart":
            u.set_fail(True)
    pwm = wncs_board._pwm.duty_u16()
    if pwm > state["max_duty"]:
        state["max_duty"] = pwm
    if pwm == 0 and state["max_duty"] and state["stop_at"] < 0 and n >= 1000:
        state["stop_at"] = n
    if n >= 2000:
        raise SystemExit
    real_loop()


main.loop = driven_loop
ended = "none"
try:
    main.run()
except KeyboardInterrupt:
    ended = "KeyboardInterrupt"
except OSError:
    ended = "OSError"
except SystemExit:
    ended = "SystemExit"
wdt = machine._wdts[0] if machine._wdts else None
print("RESULT", ended, state["max_duty"], wncs_board._pwm.duty_u16(), state["stop_at"],
      -1 if wdt is None else wdt.timeout, -1 if wdt is None else wdt.feeds,
      -1 if wdt is None else (time.NOW[0] - wdt.fed), main.node.logger.dropped if hasattr(main.node, "logger") else -1,
      state["frames"], state["ticks"], state["blocked_ticks"])
"""


@pytest.fixture(scope="module")
def projects(tmp_path_factory):
    d = thesis_design()
    root = tmp_path_factory.mktemp("mpy-failsafe")
    out = {}
    for role in ("plant", "wired", "controller"):
        opts = GenOptions(board="pico", role=role, controller="pi" if role in ("wired", "controller") else None)
        generate(d, opts, root / role)
        out[role] = root / role
    return out


def _drive(project, case, vm="unix"):
    script = _DRIVER.replace("SHIMS", repr(str(mpy_host_dir()))).replace("PROJECT", repr(str(project))) \
                    .replace("CASE", repr(case))
    path = project / f"_drive_{case}.py"      # a file: the 32-bit VM runs files, it has no -c
    path.write_text(script)
    res = subprocess.run([_vm(vm), str(path)], capture_output=True, text=True, timeout=120)
    line = next((ln for ln in res.stdout.splitlines() if ln.startswith("RESULT")), None)
    assert line is not None, res.stdout[-2000:] + res.stderr[-2000:]
    ended, mx, pwm, stop_at, wdt_timeout, feeds, unfed, dropped, frames, ticks, blocked = line.split()[1:]
    return {"ended": ended, "max_duty": int(mx), "pwm": int(pwm), "stop_at": int(stop_at),
            "wdt_timeout": int(wdt_timeout), "feeds": int(feeds), "unfed_ms": int(unfed), "dropped": int(dropped),
            "frames": int(frames), "ticks": int(ticks), "blocked_ticks": int(blocked), "log": res.stdout}


@needs_vm
@pytest.mark.parametrize("vm", ["unix", "vm32"])
@pytest.mark.parametrize("role", ["plant", "wired"])
@pytest.mark.parametrize("case, ended", [("interrupt", "KeyboardInterrupt"), ("uart", "OSError")])
def test_an_exception_out_of_the_loop_leaves_the_motor_stopped(projects, role, case, ended, vm):
    """On the unix port and on the 32-bit VM (the boards' 31-bit small ints)."""
    if role == "wired" and case == "uart":
        pytest.skip("the wired node has no link UART")
    if _vm(vm) is None:
        pytest.skip(f"needs the {vm} VM (scripts/setup.sh builds it)")
    r = _drive(projects[role], case, vm)
    assert r["ended"] == ended
    assert r["max_duty"] > 0, "the motor never ran: the case proves nothing"
    assert r["pwm"] == 0, f"duty_u16 {r['pwm']} after {ended}"


@needs_vm
def test_a_starved_loop_is_stopped_by_time_and_the_watchdog_is_left_unfed(projects):
    """From loop 1000 (1 s) on the tick timer stops. The ticks_ms failsafe stops the motor within
    (MISSED_FRAMES_STOP + 2) Ts of the last control frame; the watchdog (250 ms) was fed once per tick
    and is not fed after the ticks stop, so on a board it resets the chip."""
    import wncs.design.pipeline as pl

    d = pl.thesis_design()
    n_stop = int(d["link"]["missed_frames_stop"])
    r = _drive(projects["plant"], "starved")
    assert r["max_duty"] > 0 and r["pwm"] == 0
    assert 0 <= r["stop_at"] - 1000 <= (n_stop + 2) * 20 + 20, r
    assert r["wdt_timeout"] == 250 and r["feeds"] >= 45        # fed by every tick of the first second
    assert r["unfed_ms"] >= 900                                # then never: the chip would reset


@needs_vm
def test_a_cut_encoder_latches_a_stall_on_the_micropython_plant(projects):
    r = _drive(projects["plant"], "encoder")
    assert r["max_duty"] > 0 and r["pwm"] == 0
    assert 0 <= r["stop_at"] - 1000 <= 500, r       # PWM 0 within 500 ms of the last edge


@needs_vm
def test_the_controller_arms_no_watchdog_and_runs_as_before(projects):
    """The controller drives no motor: no machine.WDT (a hung one is the plant's failsafe's to catch)."""
    r = _drive(projects["controller"], "interrupt")
    assert r["ended"] == "KeyboardInterrupt" and r["wdt_timeout"] == -1


@needs_vm
@pytest.mark.parametrize("vm", ["unix", "vm32"])
@pytest.mark.parametrize("role", ["plant", "wired"])
def test_a_host_that_stops_reading_never_holds_the_loop(projects, role, vm):
    """500 ms without a byte taken by the REPL (25 ticks): every tick still steps (a sensor frame each, the
    motor under control), the lines meanwhile are dropped and counted (the first of them waits and goes out
    when the host reads again), and the log runs on afterwards."""
    if _vm(vm) is None:
        pytest.skip(f"needs the {vm} VM (scripts/setup.sh builds it)")
    from wncs.firmware.logformat import LogStream

    r = _drive(projects[role], "blocked_log", vm)
    assert r["ended"] == "SystemExit" and r["max_duty"] > 0 and r["stop_at"] == -1   # never stopped while running
    assert r["blocked_ticks"] == 25
    assert r["dropped"] == r["blocked_ticks"] - 1
    if role == "plant":
        assert r["frames"] == r["ticks"]   # a sensor frame every tick, blocked or not
    stream = LogStream(role, raw=True)
    lines = [ln for ln in r["log"].splitlines() if not ln.startswith("RESULT")]
    samples = [rec["sample"] for rec in (stream.feed(ln) for ln in lines) if rec is not None]
    assert len(samples) == r["ticks"] - r["dropped"] and stream.garbage == 0


_TICK = r"""
import sys
sys.path.insert(0, SHIMS)
sys.path.insert(1, PROJECT + "/lib")
sys.path.insert(1, PROJECT)
import machine
machine.Timer.HARD_SUPPORTED[0] = HAS_HARD
import main
import wncs_board
main.setup()
print("TICK", int(wncs_board.TICK_HARD), int(machine._timers[-1].hard), machine._timers[-1].period)
"""


@needs_vm
@pytest.mark.parametrize("vm", ["unix", "vm32"])
@pytest.mark.parametrize("board, supported, hard", [("pico", True, 1), ("pico", False, 0), ("esp32", True, 0)])
def test_the_tick_is_a_hard_timer_where_the_port_has_one(tmp_path, board, supported, hard, vm):
    """The Pico's tick asks for machine.Timer(hard=True) and takes the scheduled one on firmware that refuses
    it (before MicroPython 1.26: TypeError); the ESP32 port has no hard timer callbacks and is not asked."""
    if _vm(vm) is None:
        pytest.skip(f"needs the {vm} VM (scripts/setup.sh builds it)")
    proj = tmp_path / board
    generate(thesis_design(), GenOptions(board=board, role="plant"), proj)
    path = proj / "_tick.py"
    path.write_text(_TICK.replace("SHIMS", repr(str(mpy_host_dir()))).replace("PROJECT", repr(str(proj)))
                    .replace("HAS_HARD", repr(supported)))
    res = subprocess.run([_vm(vm), str(path)], capture_output=True, text=True, timeout=60)
    line = next((ln for ln in res.stdout.splitlines() if ln.startswith("TICK")), None)
    assert line is not None, res.stdout + res.stderr
    assert line.split()[1:] == [str(hard), str(hard), "20"]
