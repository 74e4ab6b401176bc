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
