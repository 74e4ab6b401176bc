"""wncs-project.json: the manifest of every golden project agrees with the project's own headers.

The headers are what the compiler sees; the manifest is what the emulator and the serial tools
read. They are rendered from the same values, and this test reads the golden files (not the
generator) so a drift between the two shows up as a failing golden, not a silent mismatch.
"""

from __future__ import annotations

import json
import re

import pytest

from conftest import ROOT
import goldens as golden
from wncs import abi
from wncs.errors import WncsError
from wncs.firmware import protocol, variants
from wncs.firmware.manifest import PROJECT_FILE, load_manifest, log_spec_of

HOST = ROOT / "host"


def _golden(name: str, rel: str) -> str:
    return (golden.GOLDEN_DIR / name / (rel + golden.SUFFIX)).read_text(encoding="utf-8")


def _define(text: str, macro: str) -> str | None:
    m = re.search(rf"^#define {macro} (\S+)", text, re.M)
    return m.group(1) if m else None


@pytest.mark.parametrize("name", sorted(golden.VARIANTS))
def test_manifest_matches_the_headers(name, tmp_path):
    text = _golden(name, PROJECT_FILE)
    (tmp_path / PROJECT_FILE).write_text(text, encoding="utf-8")
    man = load_manifest(tmp_path)
    board_h = _golden(name, "include/wncs_board.h")
    design_h = _golden(name, "include/wncs_design.h")
    main = _golden(name, "src/main.cpp")
    opts = golden.VARIANTS[name]
    assert man["board"]["name"] == opts.board == json.loads(_define(board_h, "WNCS_BOARD_NAME"))
    assert man["board"]["pwm_max"] == int(_define(board_h, "WNCS_PWM_MAX"))
    assert man["board"]["pwm_max"] == (1 << man["board"]["pwm_bits"]) - 1
    word = re.search(r"^#if WNCS_WORD_BITS != (\d+)$", design_h, re.M)
    assert man["board"]["word_bits"] == int(word.group(1))
    assert f"{man['ts_ms']}u" == _define(design_h, "WNCS_TS_MS") and man["ts_s"] == man["ts_ms"] / 1000
    assert man["role"] == opts.role
    if opts.controller is not None:
        assert (man["controller"], man["delay_model"]) == (opts.controller, opts.delay_model)
    if man["link"] is not None:
        assert f"{man['link']['baud']}UL" == _define(design_h, "WNCS_LINK_BAUD")
        if _define(board_h, "WNCS_LINK") == "wncs_link_uart0":
            # the Uno's own USART0 driver (templates/boards/uno_link_uart.h.j2): the port the user wires is Serial's,
            # at the manifest's baud (the driver's generated UBRR0 comment names it)
            assert man["link"]["port"] == "Serial" and f"8N1, {man['link']['baud']} baud: UBRR0" in board_h
        else:
            assert man["link"]["port"] == _define(board_h, "WNCS_LINK")
    if man["log"] is not None:
        assert man["log"]["baud"] == int(_define(board_h, "WNCS_LOG_BAUD"))
        header = protocol.log_header(opts.role)
        assert [f.name for f in log_spec_of(man)] == list(protocol.log_fields(opts.role))
        n = len(man["log"]["fields"])
        if opts.role == "controller":
            # the deferred log (wncs_log.h): the header in flash, the columns stored in order
            assert man["log"]["header"] == header and f'= "{header}";' in main
            stored = re.findall(r"v\[(\d+)\] = \(int32_t\)\(.*?\); /\* (\w+) \*/", main)
            assert stored == [(str(i), f["name"]) for i, f in enumerate(man["log"]["fields"])]
        else:
            assert man["log"]["header"] == header and f'F("{header}")' in main
            # the sketch prints exactly the manifest's columns, in its order, one print per column
            block = main[main.index(f"/* {header}"):]
            prints = re.findall(r"WNCS_LOG\.print(ln)?\((?!',')(?!F\()", block)
            assert [bool(p) for p in prints[:n]] == [False] * (n - 1) + [True]
    else:
        assert opts.role in ("echo-slave", "hc05-at") or "WNCS_LOG.print(" not in main
    assert man["regenerate"] in man["generated"] and man["design_sha256"] in man["generated"]
    # the emulator's view of the design ABI is the header's values, every one of them
    ids = {f"WNCS_{n}": v for n, v, _ in variants.constants()}
    view = man["design_abi"]
    for key, value in view["values"].items():
        lit = _define(design_h, abi.param(key).c_macro)
        assert lit is not None, key
        assert (ids[lit] if lit in ids else int(lit.rstrip("UL").rstrip("u"))) == value, key
    for key, n in view["arrays"].items():
        assert re.search(rf"{abi.param(key).c_macro}\[[^\]]+\][^=]*= \{{", design_h), key
    assert view["version"] == abi.ABI_VERSION and f"#define WNCS_DESIGN_ABI_VERSION {abi.ABI_VERSION}u" in design_h


def test_bad_manifests_give_one_line(tmp_path):
    with pytest.raises(WncsError, match="not found.*regenerate"):
        load_manifest(tmp_path)
    p = tmp_path / PROJECT_FILE
    for text, needle in (("{", "not valid JSON"), ('{"format": "x"}', "not a wncs-project manifest"),
                         ('{"format": "wncs-project", "format_version": 99}', "format version 99"),
                         ('{"format": "wncs-project", "format_version": 2}', "lacks wncs_version")):
        p.write_text(text, encoding="utf-8")
        with pytest.raises(WncsError, match=needle):
            load_manifest(tmp_path)
    good = json.loads(_golden("uno-controller-pi", PROJECT_FILE))
    good["log"]["fields"] = good["log"]["fields"][:-1]
    p.write_text(json.dumps(good), encoding="utf-8")
    with pytest.raises(WncsError, match="log columns of role 'controller'"):
        load_manifest(tmp_path)
    # a project of another design ABI: one line naming both versions and the regenerate command
    good = json.loads(_golden("uno-controller-pi", PROJECT_FILE))
    good["design_abi"]["version"] = 0
    p.write_text(json.dumps(good), encoding="utf-8")
    with pytest.raises(WncsError, match=rf"design ABI v0, this wncs reads v{abi.ABI_VERSION}; regenerate it: gen-firmware --board uno"):
        load_manifest(tmp_path)


def test_the_emulator_reads_no_header_with_a_regex():
    """The emulator's modules take the board facts from the manifest: no regex, no header read."""
    for mod in ("emulator", "nodebuild", "node", "cosim", "simresult", "motor"):
        src = (HOST / "wncs" / "sim" / f"{mod}.py").read_text(encoding="utf-8")
        assert not re.search(r"^import re$|^from re import|re\.(search|match|compile|findall)\(", src, re.M), mod
        # nor looks for a macro in a header's text
        assert "#define" not in src and "#if WNCS" not in src, mod


def test_log_print_statements_come_from_the_definition():
    from wncs.firmware.logformat import log_print_c, parse_log_line

    exprs = {"t_ms": "now", "sample": "s", "duty": "d", "counts": "c"}
    assert log_print_c("ident", exprs, indent="") == (
        "WNCS_LOG.print(now); WNCS_LOG.print(',');\nWNCS_LOG.print(s); WNCS_LOG.print(',');\n"
        "WNCS_LOG.print(d); WNCS_LOG.print(',');\nWNCS_LOG.println(c);")
    with pytest.raises(WncsError, match="misses counts"):
        log_print_c("ident", {k: v for k, v in exprs.items() if k != "counts"})
    with pytest.raises(WncsError, match="gives rtt_ms"):
        log_print_c("ident", dict(exprs, rtt_ms="x"))
    # the scales of the definition are what the reader applies: 1234 centi-rps = 12.34 rps exactly
    rec = parse_log_line("1240,62,1234,-5,180,80,-125,1,250,0", "controller")
    assert rec == {"role": "controller", "t_s": 1.24, "sample": 62, "setpoint_rps": 12.34, "speed_rps": -0.05,
                   "duty": 180, "rtt_s": 0.08, "fb_rps": -1.25, "fault": 1, "step_max_s": 0.00025, "overruns": 0}
    assert parse_log_line("1240,62,1234,5,-180,80,-125,0", "controller") is None  # duty is unsigned
