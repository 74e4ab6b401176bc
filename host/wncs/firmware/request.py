"""What ``gen-firmware`` is asked for, checked and completed: the first stage of generation.

:class:`GenOptions` is the request as the user typed it (board, role, variant flags);
:func:`resolve_options` checks every flag and combination against the design and fills in the
defaults, giving a :class:`Resolved` whose fields are registry members. Every later stage
(:mod:`wncs.firmware.fixeddesign`, the renderers, :mod:`wncs.firmware.project`) takes a
:class:`Resolved` and never re-reads a flag.
"""

from __future__ import annotations

from dataclasses import dataclass

from wncs.design.loop import firmware_delay_model, resolve_loop
from wncs.errors import WncsError
from wncs.firmware.boards import Board, load_board
from wncs.firmware.linkrate import check_link_rate
from wncs.registry import FIRMWARE_CONTROLLERS, LOOP_ROLES, ControllerKind, DelayModel, Role, SetpointSource

__all__ = ["BUILTIN_DESIGN", "GenOptions", "Resolved", "precheck", "resolve_options"]

#: ``design_source`` of the built-in thesis design (no ``--design``).
BUILTIN_DESIGN = "thesis defaults"


@dataclass
class GenOptions:
    """What ``gen-firmware`` was asked for (``None`` = take it from the design)."""

    board: str
    role: str
    controller: str | None = None
    delay_model: str | None = None
    delay: float | None = None
    setpoint: str | None = None


@dataclass
class Resolved:
    """Validated options with every default filled in (registry members, not bare strings)."""

    board: Board
    role: Role
    controller: ControllerKind | None
    delay_model: DelayModel | None
    delay: float | None
    setpoint: SetpointSource | None

    def command(self) -> str:
        """The canonical command line that regenerates the project (for banners)."""
        parts = ["gen-firmware", f"--board {self.board.spec or self.board.name}", f"--role {self.role}"]
        if self.controller:
            parts.append(f"--controller {self.controller}")
        if self.delay_model:
            parts.append(f"--delay-model {self.delay_model}")
        if self.delay is not None:
            parts.append(f"--delay {self.delay:g}")
        if self.setpoint:
            parts.append(f"--setpoint {self.setpoint}")
        return " ".join(parts)

    def controller_line(self) -> str | None:
        """The controller in one line for the project README (None for roles without a loop)."""
        if not self.controller:
            return None
        if not self.controller.predictor:
            return "discrete PI"
        if self.controller.fixed_delay:
            return f"classical Smith predictor ({self.delay_model}, fixed delay {self.delay * 1000:g} ms) + PI"
        return f"adaptive Smith predictor ({self.delay_model}, delay from the RTT estimator) + PI"


def precheck(opts: GenOptions) -> Board:
    """The checks that need no design (board, role, flag combinations): run first, so a typo fails fast."""
    board = load_board(opts.board)
    role = Role.parse(opts.role, "role")
    if opts.controller is not None and not role.loop:
        raise WncsError(f"--controller applies to --role {' or '.join(LOOP_ROLES)}, not {role}")
    if opts.controller is not None:
        ControllerKind.parse(opts.controller, "controller", FIRMWARE_CONTROLLERS)
    if opts.setpoint is not None and not role.loop:
        raise WncsError(f"--setpoint applies to --role {' or '.join(LOOP_ROLES)}, not {role}")
    if opts.setpoint is not None:
        SetpointSource.parse(opts.setpoint, "setpoint source")
    if opts.delay_model is not None:
        firmware_delay_model(opts.delay_model, flag=True)
    return board


def resolve_options(design: dict, opts: GenOptions) -> Resolved:
    """Check the board, role and variant combination; fill in defaults from the design.

    Raises
    ------
    WncsError
        One line naming the bad flag or combination.
    """
    board = precheck(opts)
    role = Role(opts.role)
    loop = resolve_loop(design, role, opts.controller, opts.delay_model, opts.delay)
    setpoint = SetpointSource(opts.setpoint or SetpointSource.PROFILE) if role.loop else None
    if role.link:
        check_link_rate(board, int(design["link"]["baud"]))
    return Resolved(board, role, loop.controller, loop.delay_model, loop.delay, setpoint)
