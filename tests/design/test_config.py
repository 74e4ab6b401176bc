"""wncs.toml validation: unknown keys and bad values are errors naming the key."""

import pytest

from wncs.design.config import load_config
from wncs.errors import WncsError


def test_defaults_are_the_thesis_motor():
    cfg = load_config()
    assert cfg["plant"]["num"] == [4.159] and cfg["plant"]["den"] == [1.0, 3.888]
    assert cfg["sampling"]["ts"] == 0.02
    assert (cfg["controller"]["kp"], cfg["controller"]["ki"]) == (1.69, 7.44)
    assert cfg["actuator"]["max"] == 255


def test_override_keeps_other_defaults(tmp_path):
    p = tmp_path / "wncs.toml"
    p.write_text("[controller]\nkp = 2.5\n")
    cfg = load_config(p)
    assert cfg["controller"]["kp"] == 2.5 and cfg["controller"]["ki"] == 7.44


@pytest.mark.parametrize(
    "text, needle",
    [
        ("[controler]\nkp=1\n", "unknown section [controler]"),
        ("[controller]\nkpp = 1\n", "unknown key controller.kpp"),
        ("[controller]\nkp = \"abc\"\n", "controller.kp must be a number"),
        ("[controller]\nkp = -1\n", "controller.kp must be a number >= 0"),
        ("[sampling]\nts = 0\n", "sampling.ts must be a whole number of milliseconds"),
        ("[delay]\nmodel = \"taylor\"\n", "delay.model must be one of"),
        ("[plant]\nden = [0, 1]\n", "plant.den must be a list whose first"),
        ("[actuator]\nmax = -5\n", "actuator.max must be greater than actuator.min"),
        ("[link]\nbaud = 1234\n", "link.baud must be one of"),
        ("[setpoint]\nprofile = [[1, 2], [0, 3]]\n", "setpoint.profile must be"),
        ("this is not toml", "is not valid TOML"),
    ],
)
def test_bad_config_names_the_key(tmp_path, text, needle):
    p = tmp_path / "wncs.toml"
    p.write_text(text)
    with pytest.raises(WncsError) as exc:
        load_config(p)
    assert needle in str(exc.value)
    assert "\n" not in str(exc.value)


def test_missing_file(tmp_path):
    with pytest.raises(WncsError, match="does not exist"):
        load_config(tmp_path / "nope.toml")


def test_failsafe_time_becomes_whole_samples(tmp_path):
    from wncs.design.pipeline import build_design

    d = build_design(load_config())
    assert d["link"] == {"baud": 57600, "missed_frames_stop": 15, "failsafe_s": pytest.approx(0.3),
                         "overdue_ms": 10, "overdue_source": "auto",          # auto: Ts/2 = 10 ms
                         "auth": "chaskey12-32"}                              # a new design: the authenticated link
    p = tmp_path / "wncs.toml"
    p.write_text("[link]\nfailsafe_s = 0.21\n")  # rounded up: never stop earlier than asked
    assert build_design(load_config(p))["link"]["missed_frames_stop"] == 11
    p.write_text("[link]\nmissed_frames_stop = 5\n")  # the older form still works, instead of the default time
    link = build_design(load_config(p))["link"]
    assert link["missed_frames_stop"] == 5 and link["failsafe_s"] == pytest.approx(0.1)


@pytest.mark.parametrize("text, needle", [
    ("[link]\nfailsafe_s = 0.3\nmissed_frames_stop = 5\n", "give exactly one of link.failsafe_s"),
    ("[link]\nfailsafe_s = 0\n", "link.failsafe_s must be a number > 0"),
    ("[link]\nfailsafe_s = 5.01\n", "link.failsafe_s must be"),
])
def test_bad_failsafe(tmp_path, text, needle):
    p = tmp_path / "wncs.toml"
    p.write_text(text)
    with pytest.raises(WncsError) as exc:
        load_config(p)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_overrun_limit(tmp_path):
    """sampling.overrun: the fraction of Ts past which a node's loop() is an overrun, in the design and in
    every generated node (WNCS_OVERRUN_US, OVERRUN_US); out of (0, 1] in a config or a design: one line."""
    from wncs.design.pipeline import build_design, validate_design
    from wncs.firmware.fixeddesign import fixed_design
    from wncs.firmware.request import GenOptions, resolve_options

    d = build_design(load_config())
    assert d["timing"] == {"overrun": 0.5}
    fx = fixed_design(d, resolve_options(d, GenOptions(board="uno", role="plant")))
    assert dict(fx.values)["overrun_us"] == 10000   # 0.5 x 20 ms
    p = tmp_path / "wncs.toml"
    p.write_text("[sampling]\noverrun = 0.25\n")
    d4 = build_design(load_config(p))
    assert dict(fixed_design(d4, resolve_options(d4, GenOptions(board="uno", role="plant"))).values)["overrun_us"] == 5000
    for bad in ("0", "1.5", "-0.1", '"half"'):
        p.write_text(f"[sampling]\noverrun = {bad}\n")
        with pytest.raises(WncsError, match="sampling.overrun") as exc:
            load_config(p)
        assert "\n" not in str(exc.value)
    for bad in (0, 2, True, "x"):
        with pytest.raises(WncsError, match=r"timing.overrun must be a fraction of ts in \(0, 1\]"):
            validate_design(dict(d, timing={"overrun": bad}))
    old = {k: v for k, v in d.items() if k != "timing"}   # a design written before it: Ts/2
    assert dict(fixed_design(validate_design(old), resolve_options(old, GenOptions(board="uno", role="plant"))).values)[
        "overrun_us"] == 10000


def test_overdue_margin(tmp_path):
    """link.overdue_s: the controller's deadline for a sensor frame after its expected arrival, in whole ms."""
    from wncs.design.pipeline import build_design

    p = tmp_path / "wncs.toml"
    p.write_text("[link]\noverdue_s = 0.0155\n")
    link = build_design(load_config(p))["link"]
    assert (link["overdue_ms"], link["overdue_source"]) == (16, "config")   # rounded to the ms


@pytest.mark.parametrize("text, needle, at_design", [
    ("[link]\noverdue_s = 0\n", "link.overdue_s must be", False),
    ("[link]\noverdue_s = \"soon\"\n", "link.overdue_s", False),
    ("[link]\noverdue_s = 0.02\n", "below Ts = 20 ms", True),          # = Ts: the next frame's arrival
    ("[link]\noverdue_s = 0.0004\n", "at least 1 ms", True),
])
def test_bad_overdue(tmp_path, text, needle, at_design):
    from wncs.design.pipeline import build_design

    p = tmp_path / "wncs.toml"
    p.write_text(text)
    with pytest.raises(WncsError) as exc:
        build_design(load_config(p)) if at_design else load_config(p)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_failsafe_beyond_254_samples(tmp_path):
    from wncs.design.pipeline import build_design

    p = tmp_path / "wncs.toml"
    p.write_text("[link]\nfailsafe_s = 5.0\n")  # 250 samples: fine; at Ts = 10 ms it is 500
    assert build_design(load_config(p))["link"]["missed_frames_stop"] == 250
    p.write_text("[link]\nfailsafe_s = 5.0\n[sampling]\nts = 0.01\n")
    with pytest.raises(WncsError, match="1..254 samples"):
        build_design(load_config(p))
