"""Render the MicroPython project of one node (``gen-firmware --board pico|esp32``).

The third stage of generation for a MicroPython board (``board.kind = "micropython"``), the twin of
:mod:`wncs.firmware.render_c`: the same request, the same numbers (:mod:`wncs.firmware.fixeddesign`:
a 32-bit MicroPython board gets exactly the Due's Q formats and integers), the same banner and
manifest. What is rendered for one (board, role):

``main.py``
    The role: ``setup()`` once, ``loop()`` forever, on the node classes of ``lib/wncs_node.py``
    (``templates/mpy/main.py.j2``).
``wncs_design.py``
    The design's integers (Q formats, PI, plant model, delay table, profile).
``wncs_board.py``
    The board layer on ``machine``: PWM duty_u16, encoder Pin IRQ, Timer tick, link UART, log
    (``templates/mpy/wncs_board.py.j2`` from ``boards/<board>.toml``).
``lib/``
    The MicroPython runtime (a copy of ``firmware/mpy/``, :func:`wncs.assets.mpy_runtime_dir`)
    and the link protocol module generated from :data:`wncs.firmware.protocol.PROTOCOL`.
``README.md``, ``wncs-report.txt``, ``wncs-project.json``
    Wiring, mpremote deploy steps; the quantisation report; the manifest
    (:mod:`wncs.firmware.manifest`: board, role, variant, Ts, link and log columns).
"""

from __future__ import annotations

from wncs import __version__, abi
from wncs.assets import mpy_runtime_dir
from wncs.firmware import linkauth, protocol, variants
from wncs.firmware.fixeddesign import FixedDesign
from wncs.firmware.manifest import PROJECT_FILE, build_manifest, render_manifest
from wncs.firmware.mpyref import RUNTIME_MODULES  # re-exported: the modules a project's lib/ gets
from wncs.firmware.provenance import Provenance
from wncs.firmware.request import Resolved
from wncs.firmware.templating import environment, one_line, py_comment
from wncs.firmware.wiring import wiring
from wncs.registry import DUTY_Q12_MAX, MODEL_FULL_SCALE, Discretisation, Role

__all__ = ["RUNTIME_MODULES", "NODE_CLASSES", "PyDesign", "render_mpy_project", "py_literal"]

#: role -> node class of ``wncs_node`` (hc05-at is a passthrough in main.py).
NODE_CLASSES = {
    Role.CONTROLLER: "ControllerNode",
    Role.PLANT: "PlantNode",
    Role.WIRED: "WiredNode",
    Role.IDENT: "IdentNode",
    Role.ECHO_MASTER: "EchoMaster",
    Role.ECHO_SLAVE: "EchoSlave",
}


def py_literal(v) -> str:
    """A board-file value as a Python literal (pin numbers stay ints, pin names become strings)."""
    if isinstance(v, bool):
        return "True" if v else "False"
    if isinstance(v, int):
        return str(v)
    return repr(str(v))


def _env():
    env = environment()
    env.filters.setdefault("py", py_literal)
    return env


class PyDesign:
    """The MicroPython text of one node's design ABI values: ``NAME = value  # doc (unit): origin``."""

    def __init__(self, fx: FixedDesign):
        self.fx = fx
        self.v = fx.values
        self.params = abi.params(fx.groups)

    def _comment(self, p: abi.Param) -> str:
        return py_comment(abi.describe(p, self.fx.origin.get(p.name)))

    def line(self, name: str) -> str:
        """One value: a scalar, or an array as a tuple (8 values per line when long)."""
        p = abi.param(name)
        x = self.v[name]
        if not p.is_array:
            return f"{p.py_name} = {int(x)}  # {self._comment(p)}"
        vals = [str(int(y)) for y in x]
        if len(vals) <= 16:
            return f"# {self._comment(p)}\n{p.py_name} = ({', '.join(vals)}{',' if len(vals) == 1 else ''})"
        rows = [", ".join(vals[i:i + 8]) + "," for i in range(0, len(vals), 8)]
        return f"# {self._comment(p)}\n{p.py_name} = (\n" + "\n".join("    " + r for r in rows) + "\n)"

    def block(self, group: abi.Group) -> list[str]:
        """Every value of ``group``: scalars first, then arrays (the order of wncs_design.h)."""
        ps = [p for p in self.params if p.group is group]
        return [self.line(p.name) for p in ps if not p.is_array] + [self.line(p.name) for p in ps if p.is_array]


def render_mpy_project(design: dict, res: Resolved, fx: FixedDesign, prov: Provenance, key: bytes | None = None) -> dict:
    """Render every file of one MicroPython project in memory.

    Parameters are those of :func:`wncs.firmware.render_c.render_c_project`.

    Returns
    -------
    files : dict
        Relative path -> text.
    """
    board = res.board
    proto = protocol.protocol_for(design)
    env = _env()
    banner_line = prov.banner_line
    banner_py = "# " + py_comment(banner_line)
    period = int(board["micropython"]["ms_period"])
    v = fx.values
    ctx = {
        "banner_line": banner_line,
        "banner_py": banner_py,
        "board": board.data,
        "board_title": py_comment(board["board"]["title"]),
        "role": res.role,
        "Role": Role,
        "role_text": res.role.description,
        "node_class": NODE_CLASSES.get(res.role, ""),
        "controller": res.controller,
        "setpoint": res.setpoint,
        "fx": fx,
        "v": v,
        "pd": PyDesign(fx),
        "Group": abi.Group,
        "abi_version": abi.ABI_VERSION,
        "plant_method": abi.check_text("plant_method", design["plant_discrete"].get("method", Discretisation.ZOH)),
        "ms_period_bits": period.bit_length() - 1,
        "log_header": protocol.log_header(res.role) if res.role in protocol.LOG_ROLES else "",
        "duty_q12_max": DUTY_Q12_MAX,
        "model_full_scale": MODEL_FULL_SCALE,
        "proto": proto,
        "auth": key is not None,
        "key_id": linkauth.key_id(key) if key is not None else None,
    }
    files = {
        "main.py": env.get_template("mpy/main.py.j2").render(**ctx),
        "wncs_design.py": env.get_template("mpy/wncs_design.py.j2").render(**ctx),
        "wncs_board.py": env.get_template("mpy/wncs_board.py.j2").render(**ctx),
        "lib/wncs_protocol.py": protocol.render_py(proto),
        f"lib/{variants.MODULE}": variants.render_py(),
        ".gitignore": "# " + one_line(banner_line) + "\n" + linkauth.GITIGNORE,
    }
    if key is not None:
        files["wncs_key.py"] = linkauth.render_py_key(key, banner_py)
    rt = mpy_runtime_dir()
    for name in RUNTIME_MODULES:
        files[f"lib/{name}"] = (rt / name).read_text(encoding="utf-8")
    rows, notes = wiring(board, res.role, v["link_baud"], fx.floats["pot_full_rps"])
    label = str(board["pins"].get("label", "{}"))
    mcu = str(board["board"]["mcu"]).upper()
    rows = [(sig, label.format(pin) if isinstance(pin, int) else pin, to.replace("the Due's pins", f"the {mcu}'s pins"))
            for sig, pin, to in rows]
    log_line = f"{ctx['log_header']}, print() on the REPL" if ctx["log_header"] else "no log stream on this node"
    files["README.md"] = env.get_template("mpy/README.md.j2").render(
        **ctx,
        role_description=res.role.description,
        design_source=prov.shown_source,
        design_summary_line=f"design '{prov.shown_name}', Ts = {v['ts_ms']} ms, kp = {design['controller']['kp']:g}, "
                            f"ki = {design['controller']['ki']:g}",
        controller_line=res.controller_line(),
        log_line=log_line,
        wiring=rows,
        notes=notes,
    )
    files["wncs-report.txt"] = "# " + one_line(banner_line) + "\n" + fx.report_text
    link_role = res.role.link
    log_baud = int(board["log"]["baud"])
    files[PROJECT_FILE] = render_manifest(build_manifest(
        prov=prov, board=board, res=res, fx=fx, link_port=board["link"]["port"] if link_role else None,
        link_baud=v["link_baud"] if link_role else None,
        log_port=board["log"]["port"] if ctx["log_header"] else None, log_baud=log_baud,
        monitor_baud=38400 if res.role is Role.HC05_AT else log_baud, proto=proto, key=key))
    return files
