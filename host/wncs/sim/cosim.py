"""Co-simulation: the host-built plant and controller nodes and the motor over a network model.

:func:`simulate` is an event-driven co-simulation of the plant node and the
controller node over a :mod:`wncs.sim.network` link (or of the wired node),
driving the one motor model :class:`wncs.sim.motor.Motor` of the design
(thesis G(s) = 4.159/(s + 3.888) by default, 20-slot encoder):

* the plant tick every ``Ts`` at integer milliseconds: the motor is advanced
  to the tick, the encoder counts of the sample are read and the tick is
  raised on the plant node, whose ``loop()`` sends the sensor frame
  (uplink); the controller's ``loop()`` also runs at every tick and every
  millisecond between the events (:data:`POLL_MS`; its overdue-frame
  deadline, its link watchdog);
* each delivery of a :class:`wncs.sim.network.Channel` at its float arrival time
  (``next_arrival`` / ``pop_until``): the bytes go to the receiving node's RX
  FIFO, ``millis()`` is the arrival time in whole ms, and its ``loop()``
  runs; whatever it writes goes to the other direction at that instant;
* the motor holds the duty between events (exact zero-order hold) and takes
  the plant's new duty at the instant the plant node writes it: model input
  = board counts x 255 / pwm_max (the Due's 12-bit duty keeps its
  resolution; the Uno's is an 8-bit integer).

The nodes are generated (:func:`wncs.sim.nodebuild.generate_sources`), built
(:func:`wncs.sim.nodebuild.build_node`) and loaded (:class:`wncs.sim.node.Node`);
the run's record becomes a :class:`wncs.sim.simresult.SimResult`
(:func:`wncs.sim.simresult.assemble`). With ``reference=True`` the float
:class:`wncs.sim.smith.ReferenceController` runs in shadow on exactly the
frames the C node accepted, at the same ``millis()``, with the same watchdog
calls, and its duty is recorded next to the C duty.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from wncs.errors import WncsError
from wncs.firmware.boards import load_board
from wncs.firmware.manifest import load_manifest, log_spec_of
from wncs.sim.mpy_node import VMS, MpyNode
from wncs.sim.motor import DeadTimeMotor, Motor, positive_value
from wncs.sim.network import network_from_spec
from wncs.sim.sensorfault import FaultyMotor, parse_fault, stop_time
from wncs.sim.node import LOG_PORT, Node
from wncs.sim.nodebuild import build_node, generate_sources
from wncs.registry import EMULATED_CONTROLLERS, MODEL_FULL_SCALE, BoardKind, ControllerKind, NetworkPreset, Role
from wncs.sim.simresult import SimResult, assemble

__all__ = ["MAX_DURATION_S", "check_config", "EMULATED_CONTROLLERS", "SimConfig", "SimResult", "simulate"]  # EMULATED_CONTROLLERS: re-exported


@dataclass
@dataclass
class SimConfig:
    """What to simulate.

    Attributes
    ----------
    design : dict
        ``design.json`` content.
    board : str
        Board the node sources are generated for (``due``, ``uno``, ``pico``, ``esp32`` or a board
        file); both nodes unless ``controller_board`` / ``plant_board`` say otherwise. A
        MicroPython board's node runs in the MicroPython VM (:class:`wncs.sim.mpy_node.MpyNode`).
    controller_board, plant_board : str or None
        The board of one node (mixed pairs: a MicroPython controller with an Uno plant).
    controller : ControllerKind or str
        One of :data:`wncs.registry.EMULATED_CONTROLLERS` (``wired``: the single-board loop).
    delay_model : DelayModel or str or None
        Predictor delay model (default the design's).
    delay : float or None
        Classical predictor's fixed delay (s; default ``smith.tau_fixed``).
    network : str
        :func:`wncs.sim.network.network_from_spec` spec (ignored for ``wired``).
    duration : float
        Simulated time (s).
    setpoint : list of [t_s, rps] or None
        Setpoint profile compiled into the controller (default the design's).
    seed : int
        Seeds the network and the motor noise.
    motor_noise : float
        Encoder edge-position noise std, slot pitches.
    deadzone : float
        Static friction dead zone, model PWM counts.
    reference : bool
        Run :class:`wncs.sim.smith.ReferenceController` in shadow.
    motor_fault : str or None
        A fault of the motor's own sensor or shaft, ``KIND@START[:RATE]`` (:mod:`wncs.sim.sensorfault`:
        a cut encoder wire, an encoder stuck high or low, a blocked rotor, noise edges).
    plant_reset_s : float or None
        Reset the motor node (plant, or the wired board) at the first tick from this time on: its
        ``setup()`` again, as the reset button does (the interlock's latched fault is cleared).
    motor : (num, den, dead_time) or None
        The motor that runs (PWM counts -> rps, s), when it is not the design's plant: the true motor
        behind an identified model, so that a design's figures are checked on the motor itself.
    mpy_vm : {"unix", "vm32"}
        The VM a MicroPython node runs in (:data:`wncs.sim.mpy_node.VMS`): the unix port or the
        32-bit VM with the boards' 31-bit small ints.
    mpy_heap : {"off", "measure", "lock"}
        ``measure``: count the heap bytes each MicroPython node's code allocates over the run
        (``meta["heap"]``: role -> [bytes, steps]); ``lock``: run that code under
        ``micropython.heap_lock()``, so that any allocation stops the run with a WncsError.
    build_dir : str or None
        Build cache (default :func:`default_build_dir`).
    """

    design: dict
    board: str = "due"
    controller: str = ControllerKind.ADAPTIVE_SMITH
    controller_board: str | None = None
    plant_board: str | None = None
    delay_model: str | None = None
    delay: float | None = None
    network: str = NetworkPreset.P2P
    duration: float = 20.0
    setpoint: list | None = None
    seed: int = 0
    motor_noise: float = 0.0
    deadzone: float = 0.0
    reference: bool = False
    build_dir: str | None = None
    mpy_vm: str = "unix"
    mpy_heap: str = "off"
    motor_fault: str | None = None
    plant_reset_s: float | None = None
    motor: tuple | None = None



#: The longest emulated run (s), wherever its length comes from (a flag, a scenario, a design's profile): the
#: traces of one run stay in memory.
MAX_DURATION_S = 3600.0


def check_config(cfg: SimConfig) -> None:
    """Check a simulation's configuration before anything is built; a one-line WncsError naming what is wrong."""
    if not isinstance(cfg.design, dict) or "ts" not in cfg.design:
        raise WncsError("SimConfig.design must be a design dict (design.json, from `wncs design`)")
    load_board(cfg.board)  # one line naming the known boards, or the bad board file
    for b in (cfg.controller_board, cfg.plant_board):
        if b is not None:
            load_board(b)
    ControllerKind.parse(cfg.controller, "controller", EMULATED_CONTROLLERS)
    d = cfg.duration
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) or d <= 0 or d > MAX_DURATION_S:
        raise WncsError(f"duration must be a number of seconds in (0, {MAX_DURATION_S:g}] (got {d!r}): an emulated "
                        "run keeps its traces in memory")
    for name in ("motor_noise", "deadzone"):
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise WncsError(f"{name} must be a finite number >= 0 (got {v!r})")
    if cfg.setpoint is not None:
        sp = cfg.setpoint
        ok = isinstance(sp, (list, tuple)) and sp and all(
            isinstance(p, (list, tuple)) and len(p) == 2 and all(isinstance(x, (int, float)) and math.isfinite(x) for x in p)
            for p in sp)
        if not ok or any(b[0] <= a[0] for a, b in zip(sp, sp[1:])) or sp[0][0] < 0:
            raise WncsError("setpoint must be a list of [t_s, rps] pairs with increasing t_s >= 0, e.g. [[0, 100], [4, 150]]")
    if cfg.mpy_vm not in VMS:
        raise WncsError(f"mpy_vm must be one of {', '.join(VMS)} (got {cfg.mpy_vm!r})")
    if cfg.motor_fault is not None:
        parse_fault(cfg.motor_fault)
    r = cfg.plant_reset_s
    if r is not None and (isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r < 0):
        raise WncsError(f"plant_reset_s must be a time >= 0 s or None (got {r!r})")
    if cfg.mpy_heap not in ("off", "measure", "lock"):
        raise WncsError(f"mpy_heap must be off, measure or lock (got {cfg.mpy_heap!r})")
    if cfg.motor is not None:
        m = cfg.motor
        if not (isinstance(m, (list, tuple)) and len(m) == 3):
            raise WncsError("motor must be (num, den, dead_time): the continuous motor in PWM counts -> rps and its "
                            "dead time in s")
        positive_value("motor dead time", m[2], allow_zero=True)



def simulate(cfg: SimConfig) -> SimResult:
    """Run one closed loop of the generated firmware on the host (see the module docstring).

    Raises
    ------
    WncsError
        Bad configuration, a design the generator rejects, or no host compiler.
    """
    check_config(cfg)
    design = dict(cfg.design)
    if cfg.setpoint is not None:
        design["setpoint"] = dict(design.get("setpoint", {}), profile=[[float(t), float(r)] for t, r in cfg.setpoint])
    wall0 = time.perf_counter()
    bdir = cfg.build_dir
    kind = ControllerKind(cfg.controller)
    wired = kind is ControllerKind.WIRED
    ts = float(design["ts"])
    ts_ms = int(round(ts * 1000))
    cboard = cfg.controller_board or cfg.board
    pboard = cfg.plant_board or cfg.board
    if wired:
        src = generate_sources(design, cboard, Role.WIRED, ControllerKind.PI, build_dir=bdir)
        srcs = [(cboard, src)]
    else:
        psrc = generate_sources(design, pboard, Role.PLANT, build_dir=bdir)
        src = generate_sources(design, cboard, Role.CONTROLLER, kind,
                               cfg.delay_model if kind.predictor else None,
                               cfg.delay if kind.fixed_delay else None, build_dir=bdir)
        srcs = [(pboard, psrc), (cboard, src)]
    # a MicroPython project runs as it is (MpyNode); a C project is built for the host
    libs = [(b, p if load_board(b).kind == BoardKind.MICROPYTHON else build_node(p, bdir)) for b, p in srcs]
    log_spec = log_spec_of(load_manifest(src))  # the logging node's columns, by name
    wall_build = time.perf_counter() - wall0
    if cfg.motor is not None:
        m_num, m_den, m_dead = cfg.motor
    else:
        m_num, m_den, m_dead = design["plant"]["num"], design["plant"]["den"], design["plant"].get("input_delay", 0.0)
    motor = Motor(m_num, m_den, slots=int(design["sensor"]["slots"]),
                  noise_std=float(cfg.motor_noise), deadzone=float(cfg.deadzone), seed=cfg.seed)
    if float(m_dead or 0.0) > 0:
        motor = DeadTimeMotor(motor, float(m_dead))   # the motor's dead time
    fault = parse_fault(cfg.motor_fault) if cfg.motor_fault is not None else None
    if fault is not None:
        edge_us = int(load_manifest(srcs[0][1])["design_abi"]["values"]["guard_edge_us"])  # the motor node's glitch filter
        motor = FaultyMotor(motor, fault, edge_us * 1e-6, seed=cfg.seed)
    nodes = []
    try:
        for b, p in libs:
            if load_board(b).kind is BoardKind.MICROPYTHON:

                nodes.append(MpyNode(p, vm=cfg.mpy_vm))
                if cfg.mpy_heap != "off":
                    nodes[-1].measure(True, heap_lock=cfg.mpy_heap == "lock")
            else:
                nodes.append(Node(p))
        t1 = time.perf_counter()
        if wired:
            raw = _run_wired(nodes[0], motor, cfg, ts_ms)
        else:
            raw = _run_network(nodes[0], nodes[1], motor, cfg, design, ts_ms)
        wall_run = time.perf_counter() - t1
        res = assemble(raw, cfg, design, nodes, ts_ms, log_spec)
        if fault is not None:
            until = math.inf if cfg.plant_reset_s is None else float(cfg.plant_reset_s)
            res.meta["motor_fault"] = {"spec": fault.spec, "stop_s": stop_time(raw["pwm_writes"], fault.start_s, until)}
        if cfg.mpy_heap != "off":
            roles = [str(Role.WIRED)] if wired else [str(Role.PLANT), str(Role.CONTROLLER)]
            res.meta["heap"] = {r: list(n.alloc) for r, n in zip(roles, nodes) if isinstance(n, MpyNode)}
    finally:
        for n in nodes:
            n.close()
    res.meta.update({
        "board": cfg.board, "controller_board": cboard, "plant_board": pboard, "controller": cfg.controller, "duration_s": float(cfg.duration),
        "wall_build_s": wall_build, "wall_run_s": wall_run,
        "realtime_factor": float(cfg.duration) / wall_run if wall_run > 0 else math.inf,
        "wall_total_s": time.perf_counter() - wall0,
    })
    return res


def _run_wired(node: Node, motor: Motor, cfg: SimConfig, ts_ms: int) -> dict:
    pwm_max = node.duty_max          # the node's duties (its log) are in its control counts
    scale = MODEL_FULL_SCALE / node.pwm_max     # its PWM counts -> model counts
    node.setup(0)
    t_end = int(round(cfg.duration * 1000))
    tick_speed, tick_counts = [], []
    tr_t, tr_v, tr_u = [], [], []
    pwm_writes = []  # (t_s, duty Q12) of every PWM write
    step = node._step
    pwm_state = node._pwm
    t_motor = 0.0
    k = ts_ms
    reset_ms = _reset_ms(cfg)
    while k <= t_end:
        tt = k * 0.001
        motor.advance(tt - t_motor)
        t_motor = tt
        if k >= reset_ms:
            reset_ms = math.inf
            node.setup(k)     # the reset button: setup() again
        c = abs(motor.read_encoder())  # a single-channel encoder counts its edges either way
        tick_speed.append(motor.speed)
        tick_counts.append(c)
        if step(k, None, 0, c) & 0x10000:
            motor.set_duty(pwm_state[1] * scale)
            pwm_writes.append((tt, int(pwm_state[0])))
        tr_t.append(tt)
        tr_v.append(motor.speed)
        tr_u.append(motor.u)
        k += ts_ms
    return {"single_board": True, "tick_speed": tick_speed, "tick_counts": tick_counts, "trace": (tr_t, tr_v, tr_u),
            "pwm_writes": pwm_writes,
            "log": node.pop(LOG_PORT).decode("ascii", "replace"), "pwm_max": pwm_max}


def _reset_ms(cfg: SimConfig) -> float:
    """The ms of the motor node's reset (inf: none)."""
    return math.inf if cfg.plant_reset_s is None else math.ceil(float(cfg.plant_reset_s) * 1000.0)


#: Idle ``loop()`` calls of the controller between events, every this many ms: a node's loop() spins
#: in well under 1 ms on every board, so its overdue-frame deadline (``wncs_ctrl_on_time``) is met to
#: the ms. The same for C and MicroPython nodes, so that the two run frame for frame alike.
POLL_MS = 1


def _run_network(plant: Node, ctrl: Node, motor: Motor, cfg: SimConfig, design: dict, ts_ms: int) -> dict:
    net = network_from_spec(cfg.network, seed=cfg.seed, baud=float(design["link"]["baud"]))
    up, down = net.uplink, net.downlink
    pwm_max = ctrl.duty_max          # the controller's duties (its log) are in its control counts
    scale = MODEL_FULL_SCALE / plant.pwm_max    # the plant's PWM counts -> model counts
    plant.capture(LOG_PORT, False)
    plant.setup(0)
    ctrl.setup(0)
    t_end = int(round(cfg.duration * 1000))
    tick_speed = []
    ctrl_loop_ms = []
    tr_t, tr_v, tr_u = [], [], []
    pstep, cstep = plant._step, ctrl._step
    pchunks, cchunks = plant._chunks, ctrl._chunks
    pwm_state = plant._pwm
    clens = ctrl._lens
    cmv = memoryview(ctrl._tx).cast("B")
    up_next, down_next = up.next_arrival, down.next_arrival
    up_pop, down_pop = up.pop_until, down.pop_until
    up_send, down_send = up.send, down.send
    tick_append, loop_append = tick_speed.append, ctrl_loop_ms.append
    applied = []  # (plant loop index, time, duty Q12) of every PWM write caused by a control delivery
    pwm_writes = []  # (t_s, duty Q12) of every PWM write of the plant
    t_motor = 0.0
    k = ts_ms
    inf = math.inf
    ua = up_next()
    da = down_next()
    poll_ms = POLL_MS
    p = k - ts_ms + poll_ms          # the controller's next idle loop() (between the events)
    reset_ms = _reset_ms(cfg)

    def idle_loop(t_ms, t_s):
        """The controller's loop() with no byte (its overdue deadline, watchdog, log): sends what it
        writes down the link; True if it wrote (the caller refreshes the next downlink arrival)."""
        n = cstep(t_ms, None, 0, -1) & 0xFFFF
        loop_append(t_ms)
        if n:
            for chunk in cchunks(n):
                down_send(t_s, chunk)
        return bool(n)
    while True:
        tt = k * 0.001
        ua_ = inf if ua is None else ua
        da_ = inf if da is None else da
        pt = p * 0.001 if p < k else inf
        if pt < ua_ and pt < da_:
            # controller node: an idle loop() (its overdue-frame deadline, its watchdog, its log)
            if idle_loop(p, pt):
                da = down_next()
            p += poll_ms
        elif ua_ <= tt and ua_ <= da_:
            # controller node: sensor frame(s) arrive
            got = up_pop(ua_)
            data = got[0][1] if len(got) == 1 else b"".join(d for _, d in got)
            now = int(ua_ * 1000.0)
            n = cstep(now, data, len(data), -1) & 0xFFFF
            loop_append(-now - 1 if data else now)   # a loop() with link bytes waiting: negative (_reference_rows)
            if n:
                if n == 1:
                    down_send(ua_, bytes(cmv[:clens[0]]))
                else:
                    for chunk in cchunks(n):
                        down_send(ua_, chunk)
                da = down_next()
            ua = up_next()
        elif da_ <= tt:
            # plant node: control frame(s) arrive
            motor.advance(da_ - t_motor)
            t_motor = da_
            got = down_pop(da_)
            data = got[0][1] if len(got) == 1 else b"".join(d for _, d in got)
            n = pstep(int(da_ * 1000.0), data, len(data), -1)
            if n & 0xFFFF:
                for chunk in pchunks(n & 0xFFFF):
                    up_send(da_, chunk)
                ua = up_next()
            if n & 0x10000:
                motor.set_duty(pwm_state[1] * scale)
                tr_t.append(da_)
                tr_v.append(motor.speed)
                tr_u.append(motor.u)
                applied.append((plant.loops, da_, int(pwm_state[0])))
                pwm_writes.append((da_, int(pwm_state[0])))
            da = down_next()
        else:
            if k > t_end:
                break
            motor.advance(tt - t_motor)
            t_motor = tt
            if k >= reset_ms:
                reset_ms = math.inf
                plant.setup(k, session=2)  # the reset button: setup() again (a new boot: a new session)
            c = abs(motor.read_encoder())  # a single-channel encoder counts its edges either way
            v = motor.speed
            tick_append(v)
            n = pstep(k, None, 0, c)
            if n & 0xFFFF:
                for chunk in pchunks(n & 0xFFFF):
                    up_send(tt, chunk)
                ua = up_next()
            if n & 0x10000:
                motor.set_duty(pwm_state[1] * scale)
                pwm_writes.append((tt, int(pwm_state[0])))
            tr_t.append(tt)
            tr_v.append(v)
            tr_u.append(motor.u)
            if idle_loop(k, tt):
                da = down_next()
            p = k + poll_ms
            k += ts_ms
    return {"single_board": False, "net": net, "tick_speed": tick_speed, "ctrl_loop_ms": ctrl_loop_ms,
            "trace": (tr_t, tr_v, tr_u), "applied": applied, "pwm_writes": pwm_writes, "log": ctrl.pop(LOG_PORT).decode("ascii", "replace"),
            "pwm_max": pwm_max}
