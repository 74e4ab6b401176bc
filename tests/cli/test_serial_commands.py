"""The serial CLI commands end to end: ``wncs hc05``, ``wncs monitor``, ``wncs log``, ``wncs capture``.

Each test runs the real console entry point in a subprocess (``run_cli``)
against a real pty whose other end is a fake HC-05 or a fake node thread
(from ``test_serialtools``).
"""

from __future__ import annotations

import copy
import time

import pytest

from conftest import assert_one_line_error
import goldens as golden
from wncs.firmware.project import generate
from wncs.firmware.request import GenOptions
from serial_fakes import FakeHc05, FakeNode, Pty

TIMEOUT = 60


@pytest.fixture
def pty_pair():
    p = Pty()
    yield p
    p.close()


def _records(text, n_fields):
    return [l.split(",") for l in text.splitlines()[1:] if l.count(",") == n_fields - 1]


def test_hc05_configure_master(run_cli, pty_pair):
    with FakeHc05(pty_pair) as fake:
        res = run_cli("hc05", "--port", pty_pair.path, "configure", "--role", "master", "--name", "WNCS-C",
                      "--pin", "7391", "--bind", "98d3:31:fb1234", timeout=TIMEOUT)
    assert res.rc == 0, res.stderr
    assert res.stdout.splitlines() == [
        "role: master (verified)", "name: WNCS-C (verified)", "pin: 7391 (verified)", "uart: 57600,0,0 (verified)",
        "cmode: 0 (verified)", "bind: 98d3,31,fb1234 (verified)", "address: 98d3:31:fb1234"]
    assert fake.commands[:7] == ["AT", "AT+NAME=WNCS-C", "AT+ROLE=1", "AT+PSWD=7391", "AT+UART=57600,0,0",
                                 "AT+CMODE=0", "AT+BIND=98d3,31,fb1234"]
    assert fake.state["NAME"] == "WNCS-C" and fake.state["CMODE"] == "0"


def test_hc05_configure_takes_the_rate_of_a_generated_project(run_cli, pty_pair, tmp_path):
    """The module runs at the rate the node's UART was generated for: --project reads it from the manifest
    (a design at 38400 here), --uart-baud sets it outright; a project without a link is refused before the
    port is touched."""
    design = copy.deepcopy(golden.thesis_design())
    design["link"]["baud"] = 38400
    generate(design, GenOptions(board="uno", role="plant"), tmp_path / "plant")
    generate(design, GenOptions(board="uno", role="wired"), tmp_path / "wired")
    with FakeHc05(pty_pair) as fake:
        res = run_cli("hc05", "--port", pty_pair.path, "configure", "--role", "slave", "--name", "WNCS-P",
                      "--pin", "7391", "--project", str(tmp_path / "plant"), timeout=TIMEOUT)
        assert res.rc == 0, res.stderr
        assert "AT+UART=38400,0,0" in fake.commands and "uart: 38400,0,0 (verified)" in res.stdout.splitlines()
        n = len(fake.commands)
        bad = run_cli("hc05", "--port", pty_pair.path, "configure", "--role", "slave", "--name", "WNCS-P",
                      "--pin", "7391", "--project", str(tmp_path / "wired"), timeout=TIMEOUT)
        assert bad.rc == 2 and len(fake.commands) == n
        assert_one_line_error(bad, "has no HC-05 link", "wired")
        res = run_cli("hc05", "--port", pty_pair.path, "configure", "--role", "slave", "--name", "WNCS-P",
                      "--pin", "7391", "--uart-baud", "115200", timeout=TIMEOUT)
    assert res.rc == 0, res.stderr
    assert "uart: 115200,0,0 (verified)" in res.stdout.splitlines()


def test_hc05_configure_refuses_the_factory_pin_without_insecure_pin(run_cli, pty_pair):
    with FakeHc05(pty_pair) as fake:
        res = run_cli("hc05", "--port", pty_pair.path, "configure", "--role", "slave", "--name", "WNCS-P",
                      "--pin", "1234", timeout=TIMEOUT)
        assert res.rc == 2
        assert_one_line_error(res, "'1234' is a factory PIN", "--insecure-pin")
        assert fake.commands == []
        ok = run_cli("hc05", "--port", pty_pair.path, "configure", "--role", "slave", "--name", "WNCS-P",
                     "--pin", "1234", "--insecure-pin", timeout=TIMEOUT)
    assert ok.rc == 0, ok.stderr
    assert "pin: 1234 (verified)" in ok.stdout.splitlines()


def test_hc05_at_prints_answer(run_cli, pty_pair):
    with FakeHc05(pty_pair) as fake:
        res = run_cli("hc05", "--port", pty_pair.path, "at", "AT+VERSION?", timeout=TIMEOUT)
    assert res.rc == 0, res.stderr
    assert res.stdout.splitlines() == ["+VERSION:2.0-20100601", "OK"]
    assert fake.commands == ["AT", "AT+VERSION?"]


def test_hc05_error_answer_is_one_line(run_cli, pty_pair):
    with FakeHc05(pty_pair, errors={"AT+ROLE=0": "1D"}):
        res = run_cli("hc05", "--port", pty_pair.path, "configure", "--role", "slave", "--name", "WNCS-P",
                      "--pin", "7391", timeout=TIMEOUT)
    assert res.rc == 2
    assert_one_line_error(res, "ERROR:(1D)", "AT+ROLE=0")


def test_hc05_silent_module(run_cli, pty_pair):
    with FakeHc05(pty_pair, silent=True):
        res = run_cli("hc05", "--port", pty_pair.path, "--timeout", "0.2", "at", "AT", timeout=TIMEOUT)
    assert res.rc == 2
    assert_one_line_error(res, "no answer to AT", "within 0.2 s")


@pytest.mark.parametrize("args", [
    ["hc05", "--port", "/dev/wncs-missing", "at", "AT"],
    ["monitor", "--port", "/dev/wncs-missing", "--duration", "1"],
    ["log", "--port", "/dev/wncs-missing", "-o", "run.csv", "--duration", "1"],
    ["capture", "--port", "/dev/wncs-missing", "-o", "ident.csv", "--duration", "1"],
])
def test_port_that_cannot_be_opened(run_cli, tmp_path, args):
    res = run_cli(*args, timeout=TIMEOUT)
    assert res.rc == 2
    assert_one_line_error(res, "cannot open serial port /dev/wncs-missing", "No such file or directory")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, needle", [
    (["monitor", "--port", "P", "--duration", "0"], "--duration"),
    (["capture", "--port", "P", "-o", "x.csv", "--slots", "0"], "--slots"),
    (["capture", "--port", "P", "-o", "x.csv", "--ts", "abc"], "--ts"),
    (["log", "--port", "P", "-o", "x.csv", "--role", "boss"], "--role"),
    (["hc05", "--port", "P", "configure", "--role", "king", "--name", "A", "--pin", "1"], "--role"),
    (["hc05", "--port", "P"], "ACTION"),
])
def test_bad_flags(run_cli, args, needle):
    res = run_cli(*args, timeout=TIMEOUT)
    assert res.rc == 2
    assert_one_line_error(res, needle)


def test_monitor_streams_engineering_units(run_cli, pty_pair):
    with FakeNode(pty_pair, stream=True) as node:
        res = run_cli("monitor", "--port", pty_pair.path, "--duration", "1.0", timeout=TIMEOUT)
    assert res.rc == 0, res.stderr
    lines = res.stdout.splitlines()
    assert len(lines) > 50, (res.stdout[-500:], res.stderr, node.written)
    for l in lines:
        # t=0.200s sample=10 duty=70 counts=10: the node's pattern, nothing from the garbage lines
        f = dict(kv.split("=") for kv in l.split())
        k = int(f["sample"])
        assert f == {"t": f"{20 * k / 1000:.3f}s", "sample": str(k), "duty": str(7 * k % 256), "counts": str(k % 100)}
    summary = res.stderr.strip().splitlines()
    assert len(summary) == 1 and summary[0].startswith("monitor: role=")
    assert f"records={len(lines)}" in summary[0]
    assert int(summary[0].split("garbage=")[1].split()[0]) > 0


def test_log_writes_raw_csv(run_cli, pty_pair, tmp_path):
    with FakeNode(pty_pair, stream=True, role="plant"):
        res = run_cli("log", "--port", pty_pair.path, "-o", "run.csv", "--duration", "1.0", "--role", "plant",
                      timeout=TIMEOUT)
    assert res.rc == 0, res.stderr
    text = (tmp_path / "run.csv").read_text()
    assert text.splitlines()[0] == "t_ms,sample,counts,duty,missed,fault,glitches,step_max_us,overruns"
    rows = [list(map(int, l.split(","))) for l in text.splitlines()[1:]]
    assert len(rows) > 50
    for t, k, counts, duty, missed, fault, glitches, step_max_us, overruns in rows:
        assert (t, counts, duty, missed, fault, glitches, step_max_us, overruns) == (20 * k, k % 100, 7 * k % 256, 0, 0, 0,
                                                                                    850, 0)
    assert f"wrote {len(rows)} rows" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv"]


@pytest.mark.parametrize("extra, rps_per_count", [([], 2.5), (["--slots", "40", "--ts", "0.01"], 2.5), (["--slots", "100"], 0.5)])
def test_capture_writes_identify_csv(run_cli, pty_pair, tmp_path, extra, rps_per_count):
    with FakeNode(pty_pair, stream=True):
        res = run_cli("capture", "--port", pty_pair.path, "-o", "ident.csv", "--duration", "1.0", *extra,
                      timeout=TIMEOUT)
    assert res.rc == 0, res.stderr
    lines = (tmp_path / "ident.csv").read_text().splitlines()
    slots = extra[extra.index("--slots") + 1] if "--slots" in extra else "20"
    assert lines[:2] == [f"#wncs-ident v1 pairing=same-tick slots={slots}", "time_ms,pwm,rps"]
    assert len(lines) > 50
    prev = None
    for l in lines[2:]:
        t, pwm, rps = l.split(",")
        k = int(t) // 20
        assert int(pwm) == 7 * k % 256
        # rps = counts / slots / ts, printed with 6 significant digits
        assert float(rps) == pytest.approx((k % 100) * rps_per_count, rel=1e-6, abs=1e-9)
        assert prev is None or int(t) > prev
        prev = int(t)
    assert "missing samples 0" in res.stderr


def test_capture_of_a_plant_stream_fails_cleanly(run_cli, pty_pair, tmp_path):
    with FakeNode(pty_pair, stream=True, role="plant"):
        res = run_cli("capture", "--port", pty_pair.path, "-o", "ident.csv", "--duration", "1.0", timeout=TIMEOUT)
    assert res.rc == 2
    assert_one_line_error(res, "no ident lines", "saw role=plant")
    assert not (tmp_path / "ident.csv").exists()


@pytest.fixture
def ident_project(tmp_path):
    """A Due ident project for a 100-slot encoder (0.5 rps per count at 20 ms), and an echo-slave project."""
    design = copy.deepcopy(golden.thesis_design())
    design["sensor"]["slots"] = 100
    design["sensor"]["rps_per_count"] = 1 / 100 / design["ts"]
    generate(design, GenOptions(board="due", role="ident"), tmp_path / "ident")
    generate(design, GenOptions(board="due", role="echo-slave"), tmp_path / "slave")
    return tmp_path / "ident"


def test_capture_takes_slots_ts_and_baud_from_the_project(run_cli, pty_pair, tmp_path, ident_project):
    with FakeNode(pty_pair, stream=True):
        res = run_cli("capture", "--port", pty_pair.path, "-o", "ident.csv", "--duration", "1.0",
                      "--project", ident_project, timeout=TIMEOUT)
    assert res.rc == 0, res.stderr
    head, cols, *lines = (tmp_path / "ident.csv").read_text().splitlines()
    assert head == "#wncs-ident v1 pairing=same-tick slots=100" and cols == "time_ms,pwm,rps"
    assert len(lines) > 50
    for l in lines:
        t, pwm, rps = l.split(",")
        k = int(t) // 20
        assert float(rps) == pytest.approx((k % 100) * 0.5, rel=1e-6, abs=1e-9)  # the project's 100 slots


@pytest.mark.parametrize("args, needle", [
    (["capture", "-o", "x.csv", "--slots", "20"], "--slots 20 disagrees"),
    (["monitor", "--baud", "9600"], "--baud 9600 disagrees"),
    (["log", "-o", "x.csv", "--role", "plant"], "--role plant disagrees"),
])
def test_flags_that_disagree_with_the_project(run_cli, ident_project, args, needle):
    res = run_cli(*args, "--port", "/dev/wncs-missing", "--duration", "1", "--project", ident_project,
                  timeout=TIMEOUT)
    assert res.rc == 2
    assert_one_line_error(res, needle)


def test_a_project_without_a_log_is_refused(run_cli, tmp_path, ident_project):
    res = run_cli("monitor", "--port", "/dev/wncs-missing", "--project", tmp_path / "slave", timeout=TIMEOUT)
    assert res.rc == 2
    assert_one_line_error(res, "writes no log lines")
    res = run_cli("monitor", "--port", "/dev/wncs-missing", "--project", tmp_path / "nothing", timeout=TIMEOUT)
    assert res.rc == 2
    assert_one_line_error(res, "wncs-project.json not found")


def test_hc05_at_prints_ok_only_when_the_module_sent_it(run_cli, pty_pair):
    with FakeHc05(pty_pair, no_ok_queries=True, raw={"AT+NAME=X": ["+NAME:?"]}):
        q = run_cli("hc05", "--port", pty_pair.path, "--timeout", "0.3", "at", "AT+VERSION?", timeout=TIMEOUT)
        s = run_cli("hc05", "--port", pty_pair.path, "--timeout", "0.3", "at", "AT+NAME=X", timeout=TIMEOUT)
    assert q.rc == 0 and q.stdout.splitlines() == ["+VERSION:2.0-20100601"]   # no OK line: none came
    assert "no OK from the module within 0.3 s" in q.stderr
    assert s.rc == 1 and s.stdout.splitlines() == ["+NAME:?"] and "not confirmed" in s.stderr


def test_hc05_configure_failing_at_the_pin_is_one_line_naming_the_applied_settings(run_cli, pty_pair):
    with FakeHc05(pty_pair, errors={"AT+PSWD=7391": "10"}):
        res = run_cli("hc05", "--port", pty_pair.path, "configure", "--role", "slave", "--name", "WNCS-P",
                      "--pin", "7391", timeout=TIMEOUT)
    assert_one_line_error(res, "ERROR:(10)", "already applied: NAME=WNCS-P (reads back WNCS-P), ROLE=0",
                          "not applied: UART")


@pytest.mark.parametrize("cmd", ["log", "capture"])
def test_output_folder_fails_before_recording(run_cli, pty_pair, tmp_path, cmd):
    """-o EXISTING_DIR: refused at once, not after --duration of recording (the data would be lost)."""
    (tmp_path / "adir").mkdir()
    with FakeNode(pty_pair, stream=True):
        t0 = time.monotonic()
        res = run_cli(cmd, "--port", pty_pair.path, "--duration", "30", "-o", "adir", timeout=TIMEOUT)
        took = time.monotonic() - t0
    assert_one_line_error(res, "-o adir", "is a folder")
    assert took < 15  # the interpreter's start-up only; recording would take the 30 s
