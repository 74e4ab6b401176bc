"""A node whose init fails stops in a safe state and says so (the generated C, built for the host).

The failure a generated project can really have: its configuration (``include/wncs_design.h``) and the
compile-time constants of its runtime (``lib/wncs/wncs_consts.h``) come from different designs, a
project regenerated in part. Here the constants are those of the same motor with a 40-slot encoder
(another counts-to-speed factor). Then:

* the plant latches the INIT fault: the PWM stays 0 whatever control frames say, and every sensor
  frame carries the fault (the controller's log column, ``wncs monitor``: fault=INIT);
* the wired loop latches it: duty 0 from the first tick, its log's fault column says init;
* the controller never answers (the plant's failsafe keeps the motor stopped) and its log's first
  line is the error line, which ``wncs monitor`` reports in one line.

The same projects with their own constants run normally (the check is not always failing).
"""

from __future__ import annotations

import copy
import shutil
import tempfile
from pathlib import Path

import pytest

from wncs.design.config import load_config
from wncs.design.pipeline import build_design, thesis_design
from wncs.firmware import protocol as P
from wncs.firmware.logformat import CONTROLLER_INIT_FAILED, LogStream, parse_log_error
from wncs.registry import MotorFault, Role
from wncs.sim.emulator import Node, build_node, generate_sources, host_compiler_available

pytestmark = pytest.mark.skipif(not host_compiler_available(), reason="needs the host C compiler")

CONSTS = Path("lib/wncs/wncs_consts.h")


@pytest.fixture(scope="module")
def designs():
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "wncs.toml"
        p.write_text("[sensor]\nslots = 40\n")
        other = build_design(load_config(p))
    return thesis_design(), other


def _node(designs, role, tmp_path, mismatched, controller=None):
    own, other = designs
    bdir = str(tmp_path / "build")
    src = generate_sources(own, "uno", role, controller, build_dir=bdir)
    proj = tmp_path / f"{role}-{'mixed' if mismatched else 'own'}"
    shutil.copytree(src, proj)
    if mismatched:
        alien = generate_sources(other, "uno", role, controller, build_dir=bdir)
        assert (alien / CONSTS).read_text() != (proj / CONSTS).read_text()
        shutil.copyfile(alien / CONSTS, proj / CONSTS)
    node = Node(build_node(proj, bdir))
    node.capture(0, True)
    node.setup(0)
    return node


@pytest.mark.parametrize("mismatched", [True, False])
def test_a_plant_that_fails_init_never_drives_and_reports_init(designs, tmp_path, mismatched):
    """40 samples, each answered at once at half duty: the mismatched build's PWM stays 0 and every sensor
    frame says INIT; its own build applies the duty, no INIT."""
    node = _node(designs, Role.PLANT, tmp_path, mismatched)
    proto = P.protocol_for(designs[0])
    init_bit = P.PROTOCOL.bit("sensor", "status", "fault_init")
    statuses, duties, t = [], [], 0
    for k in range(40):
        t += 20
        (frame,) = node.step(t, None, 50)
        m = P.decode(frame, proto)
        statuses.append(m["status"])
        node.step(t + 2, P.encode("control", proto, seq=(k + 1) & 0xFF, answer=m["sample"], duty=2048))
        duties.append(node.pwm()[0])
    node.close()
    if mismatched:
        assert all(s & init_bit for s in statuses) and max(duties) == 0
    else:
        assert not any(s & init_bit for s in statuses) and duties[-1] == 2048


@pytest.mark.parametrize("mismatched", [True, False])
def test_a_wired_loop_that_fails_init_logs_init_and_keeps_duty_zero(designs, tmp_path, mismatched):
    node = _node(designs, Role.WIRED, tmp_path, mismatched)
    t = 0
    duties = []
    for _ in range(30):
        t += 20
        node.step(t, None, 10)
        duties.append(node.pwm()[0])
    log = node.pop(0).decode("ascii")
    node.close()
    stream = LogStream(Role.WIRED.value, raw=True)
    recs = [r for r in (stream.feed(line) for line in log.splitlines()) if r is not None]
    assert len(recs) >= 25
    init = MotorFault.INIT.code
    if mismatched:
        assert max(duties) == 0 and all(r["fault"] == init for r in recs)
    else:
        assert max(duties) > 0 and all(r["fault"] == 0 for r in recs)


@pytest.mark.parametrize("mismatched", [True, False])
def test_a_controller_that_fails_init_never_answers_and_says_why(designs, tmp_path, mismatched):
    node = _node(designs, Role.CONTROLLER, tmp_path, mismatched, controller="pi")
    proto = P.protocol_for(designs[0])
    t, answers = 0, 0
    for k in range(30):
        t += 20
        frame = P.encode("sensor", proto, sample=k & 0xFF, counts=20, echo=k & 0xFF, hold_ms=20, status=0)
        for _ in range(4):   # a few loop() passes per sample: the log is sent in the link's quiet time
            answers += sum(len(c) for c in node.step(t, frame))
            frame = None
            t += 1
    log = node.pop(0).decode("ascii")
    node.close()
    stream = LogStream(Role.CONTROLLER.value)
    for line in log.splitlines():
        stream.feed(line)
    if mismatched:
        assert answers == 0 and stream.records == 0
        assert stream.errors == 1 and stream.last_error == parse_log_error(CONTROLLER_INIT_FAILED)
        assert log.splitlines()[0] == CONTROLLER_INIT_FAILED
    else:
        assert answers >= 25 * proto.message("control").frame_len and stream.errors == 0 and stream.records >= 25


def test_monitor_reports_the_node_error_in_one_line(run_cli):
    """`wncs monitor` on a controller that only sent its error line: exit 2, that line."""
    import os
    import threading

    from conftest import assert_one_line_error
    from serial_fakes import Pty

    pty = Pty()
    try:
        stop = threading.Event()

        def talk():
            while not stop.is_set():
                try:
                    os.write(pty.master, (CONTROLLER_INIT_FAILED + "\r\n").encode())
                except BlockingIOError:
                    pass
                stop.wait(0.2)

        th = threading.Thread(target=talk, daemon=True)
        th.start()
        res = run_cli("monitor", "--port", pty.path, "--duration", "1.5", timeout=60)
        stop.set()
        th.join()
    finally:
        pty.close()
    assert_one_line_error(res, "reports init: the controller's configuration", "regenerate the project")
