"""``wncs delay-model`` and ``wncs rtt-estimate`` end to end (subprocess, as a user runs them)."""

from __future__ import annotations

import json
import re

import control
import numpy as np
import pytest

from conftest import DATA, assert_one_line_error
from wncs.design import delay
from wncs.errors import WncsError

TABLE41 = DATA / "table41_events.csv"
TABLE41_OUT = "sample_ms,estimate_ms\n0,0\n20,20\n40,40\n60,60\n80,74\n100,60\n120,63\n140,50\n160,60\n180,59\n200,60\n"


def test_delay_model_json_pade_matches_python_control(run_cli):
    res = run_cli("delay-model", "--kind", "pade", "--tau", "0.08", "--ts", "0.02", "--json")
    assert res.rc == 0, res.stderr
    got = json.loads(res.stdout)
    assert set(got) == {"num", "den"}
    n, d = control.pade(0.08, 2)
    sysd = control.sample_system(control.tf(n, d), 0.02, method="tustin")
    den = np.asarray(sysd.den[0][0], float)
    # JSON floats round-trip exactly; 1e-9 as in the library test
    np.testing.assert_allclose(got["num"], np.asarray(sysd.num[0][0], float) / den[0], atol=1e-9)
    np.testing.assert_allclose(got["den"], den / den[0], atol=1e-9)


def test_delay_model_order1_and_exact(run_cli):
    res = run_cli("delay-model", "--kind", "pade", "--order", "1", "--tau", "0.04", "--ts", "0.02", "--json")
    got = json.loads(res.stdout)
    want = delay.discrete("pade", 0.04, 0.02, 1)
    np.testing.assert_allclose(got["num"], want[0], rtol=1e-15)
    assert len(got["den"]) == 2
    res = run_cli("delay-model", "--kind", "exact", "--tau", "0.05", "--ts", "0.02", "--json")
    assert json.loads(res.stdout) == {"num": [0.0, 0.0, 0.5, 0.5], "den": [1.0]}


def test_delay_model_difference_equation(run_cli):
    res = run_cli("delay-model", "--kind", "dfr", "--tau", "0.08", "--ts", "0.02")
    assert res.rc == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith("# G_d(z) for dfr, tau = 0.08 s, ts = 0.02 s (Tustin)")
    num, den = delay.discrete("dfr", 0.08, 0.02)
    assert lines[1].startswith(f"y[k] = {num[0]:.10g}*u[k]")
    assert f"{-den[2]:.10g}*y[k-2]".lstrip("-") in lines[1]


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--kind", "dfr", "--tau", "-0.1", "--ts", "0.02"], "--tau must be"),
        (["--kind", "dfr", "--tau", "0.1", "--ts", "0"], "--ts must be"),
        (["--kind", "dfr", "--tau", "nan", "--ts", "0.02"], "--tau must be"),
        (["--kind", "taylor", "--tau", "0.1"], "invalid choice: 'taylor'"),
        (["--kind", "dfr", "--order", "1", "--tau", "0.1"], "--order applies only to --kind pade"),
        (["--kind", "dfr", "--tau", "abc"], "--tau"),
        (["--kind", "pade", "--tau", "1e300", "--ts", "0.02"], "--tau must be a delay of 0..10 s"),
        (["--kind", "dfr", "--tau", "0.1", "--ts", "1e-300"], "--ts must be a sampling period of 0.0001..10 s"),
        (["--kind", "marshall", "--tau", "0.1", "--ts", "1e300"], "--ts must be a sampling period"),
    ],
)
def test_delay_model_bad_values(run_cli, args, needle):
    res = run_cli("delay-model", *args)
    assert res.rc == 2
    assert_one_line_error(res, needle)


def test_rtt_estimate_table41(run_cli, tmp_path):
    res = run_cli("rtt-estimate", TABLE41, "--ts", "0.02")
    assert res.rc == 0, res.stderr
    assert res.stdout == TABLE41_OUT
    assert res.stderr == ""
    res = run_cli("rtt-estimate", TABLE41, "--ts", "0.02", "-o", "est.csv")
    assert res.rc == 0 and res.stdout == ""
    assert (tmp_path / "est.csv").read_text() == TABLE41_OUT


def test_rtt_estimate_hold_column(run_cli, tmp_path):
    p = tmp_path / "ev.csv"
    p.write_text("t_ms,event,id,hold_ms\n0,send,1,\n30,recv,1,4\n")
    res = run_cli("rtt-estimate", p, "--ts", "0.02")
    assert res.stdout == "sample_ms,estimate_ms\n0,0\n20,20\n40,26\n"


def test_rtt_estimate_unknown_id_is_ignored_with_one_warning(run_cli, tmp_path):
    p = tmp_path / "ev.csv"
    p.write_text(TABLE41.read_text() + "190,recv,7\n")
    res = run_cli("rtt-estimate", p, "--ts", "0.02")
    assert res.rc == 0
    assert res.stdout == TABLE41_OUT
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and "warning" in lines[0] and "ids 7" in lines[0]


@pytest.mark.parametrize(
    "text, needle",
    [
        ("t_ms,event\n0,send\n", "missing column(s) id"),
        ("t_ms,event,id,extra\n0,send,1,2\n", "unknown column(s) extra"),
        ("t_ms,event,id\n0,ack,1\n", "line 2: unknown event 'ack'"),
        ("t_ms,event,id\n0,send,1\nabc,recv,1\n", "line 3: t_ms 'abc' is not a number"),
        ("t_ms,event,id\n0,send,x\n", "line 2: id 'x' is not an integer"),
        ("t_ms,event,id\n10,send,1\n5,recv,1\n", "line 3: time goes backwards"),
        ("t_ms,event,id\n-1,send,1\n", "negative"),
        ("t_ms,event,id\n0,send\n", "2 fields, expected 3"),
        ("", "is empty"),
    ],
)
def test_rtt_estimate_bad_csv(run_cli, tmp_path, text, needle):
    p = tmp_path / "ev.csv"
    p.write_text(text)
    res = run_cli("rtt-estimate", p, "--ts", "0.02")
    assert res.rc == 2
    assert_one_line_error(res, needle)


def test_rtt_estimate_missing_file_and_bad_ts(run_cli):
    assert_one_line_error(run_cli("rtt-estimate", "nope.csv"), "does not exist")
    assert_one_line_error(run_cli("rtt-estimate", TABLE41, "--ts", "0"), "--ts must be")


def test_rtt_estimate_of_an_event_far_in_the_future_is_refused_at_once(run_cli, tmp_path):
    """An event at t = 1e12 ms (5e10 samples of 20 ms) used to hang; now one line, before any replay."""
    import time

    p = tmp_path / "far.csv"
    p.write_text("t_ms,event,id\n0,send,1\n1e12,recv,1\n")
    t0 = time.monotonic()
    res = run_cli("rtt-estimate", p, "--ts", "0.02")
    assert time.monotonic() - t0 < 30  # interpreter start-up; the replay would take days
    assert_one_line_error(res, "5e+10 samples", "t_ms = 1e+12", "milliseconds")


def test_rtt_estimate_limit_is_exact():
    from wncs.design import rtt

    ts = 0.02
    # an event at MAX * 20 ms needs sample MAX, i.e. MAX + 1 samples: one over the limit, refused
    # before any replay (the accepted side of the limit is the 10^7-row replay itself, too slow for a test)
    with pytest.raises(WncsError, match=re.escape(f"spans {rtt.MAX_TRACE_SAMPLES + 1:.3g} samples")):
        rtt.estimate_trace([(0.0, "send", 1), (rtt.MAX_TRACE_SAMPLES * 20.0, "recv", 1)], ts)
    small = rtt.estimate_trace([(0.0, "send", 1), (40.0, "recv", 1)], ts)
    assert small == [(0.0, 0.0), (20.0, 20.0), (40.0, 40.0)]
