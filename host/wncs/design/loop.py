"""Which loop a design runs: the controller, the predictor's delay model and its fixed delay.

:func:`resolve_loop` fills in what a request leaves open from the design (``smith.mode`` ->
controller, ``delay.model``, ``smith.tau_fixed``) and rejects the combinations the firmware does
not realise. ``gen-firmware`` (:func:`wncs.firmware.request.resolve_options`) and the float
reference controller (:class:`wncs.sim.smith.ReferenceController`) both resolve through it, so
the reference always mirrors the variant that was generated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wncs.errors import WncsError
from wncs.registry import (
    FIRMWARE_DELAY_MODELS,
    PREDICTOR_CONTROLLERS,
    TABLE_MAX_MS,
    ControllerKind,
    DelayModel,
    Role,
    SmithMode,
)

__all__ = ["LoopVariant", "firmware_delay_model", "resolve_loop"]


@dataclass(frozen=True)
class LoopVariant:
    """A resolved loop: ``controller`` (None for a role without a loop), ``delay_model`` and
    ``delay`` (s, the classical predictor's fixed delay) where they apply, else None."""

    controller: ControllerKind | None
    delay_model: DelayModel | None
    delay: float | None


def firmware_delay_model(value, flag: bool) -> DelayModel:
    """``value`` as a delay model the firmware realises; ``flag``: it came from ``--delay-model`` (else the design)."""
    if value in FIRMWARE_DELAY_MODELS:
        return DelayModel(value)
    if flag:
        raise WncsError(f"unknown --delay-model '{value}'; the firmware realises {', '.join(FIRMWARE_DELAY_MODELS)}")
    raise WncsError(f"the design's delay model '{value}' has no firmware realisation; "
                    f"pass --delay-model {'|'.join(FIRMWARE_DELAY_MODELS)}")


def resolve_loop(design: dict, role: Role, controller=None, delay_model=None, delay=None) -> LoopVariant:
    """The loop variant of ``role`` for ``design``; ``None`` arguments take the design's defaults.

    Parameters
    ----------
    design : dict
        ``design.json`` content (``smith.mode``, ``smith.tau_fixed``, ``delay.model``).
    role : Role
    controller, delay_model : str, optional
        As the user typed them (``--controller``, ``--delay-model``); checked.
    delay : float, optional
        The classical predictor's fixed delay (s); ``0..TABLE_MAX_MS`` ms.

    Raises
    ------
    WncsError
        One line naming the bad flag or combination.
    """
    kind = model = fixed = None
    if role.loop:
        if controller is not None:
            kind = ControllerKind(controller)
        elif role is Role.WIRED:
            kind = ControllerKind.PI
        else:
            kind = SmithMode(design["smith"]["mode"]).controller
        if role is Role.WIRED and kind is not ControllerKind.PI:
            raise WncsError(f"the wired loop has no network delay to predict: use --controller {ControllerKind.PI} "
                            f"(or --role {Role.CONTROLLER})")
    predictor = kind is not None and kind.predictor
    if delay_model is not None and not predictor:
        raise WncsError(f"--delay-model applies to --controller {' or '.join(PREDICTOR_CONTROLLERS)}")
    if delay is not None and not (predictor and kind.fixed_delay):
        raise WncsError(f"--delay sets the classical predictor's fixed delay: use it with --controller "
                        f"{ControllerKind.SMITH} ({ControllerKind.ADAPTIVE_SMITH} measures the delay online)")
    if predictor:
        if delay_model is not None:
            model = firmware_delay_model(delay_model, flag=True)
        else:
            model = firmware_delay_model(design["delay"]["model"], flag=False)
    if predictor and kind.fixed_delay:
        fixed = design["smith"]["tau_fixed"] if delay is None else delay
        if not (isinstance(fixed, (int, float)) and math.isfinite(fixed) and 0 <= fixed <= TABLE_MAX_MS / 1000):
            raise WncsError(f"--delay must be between 0 and {TABLE_MAX_MS / 1000:g} s (got {fixed!r})")
    return LoopVariant(kind, model, fixed)
