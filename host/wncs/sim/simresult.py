"""The emulator's result record, assembled from what the nodes logged and read.

:func:`assemble` turns a co-simulation's raw record (:mod:`wncs.sim.cosim`) into
a :class:`SimResult`: the controller's (or wired node's) log lines, parsed by
column *name* and converted with the columns' scales, through the project
manifest's log definition (:func:`wncs.firmware.manifest.log_spec_of`: the one
definition :data:`wncs.firmware.logformat.LOG_ROLES`), matched with the sensor frames the
controller accepted and with the network's per-frame delays; with
``reference=True`` the float :class:`wncs.sim.smith.ReferenceController` is
replayed in shadow on exactly the frames the C node accepted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from wncs.errors import WncsError
from wncs.firmware.logformat import parse_log_header
from wncs.firmware.protocol import PROTOCOL, protocol_for
from wncs.registry import MODEL_FULL_SCALE, ControllerKind, MotorFault, Role
from wncs.sim.smith import ReferenceController

__all__ = ["SimResult", "assemble", "parse_log", "decode_frames", "status_fault", "fault_counters", "status_fault_counters", "step_time_counters"]


@dataclass
@dataclass
class SimResult:
    """Per-controller-sample arrays, a dense motor trace, counters and metadata.

    Attributes
    ----------
    t : ndarray
        Controller ``millis()`` of each sample (s).
    sample : ndarray of int
        Plant sample (tick) index, unwrapped; the tick was at ``t_sample``.
    t_sample : ndarray
        Plant tick time of the sample (s).
    r, y, fb : ndarray
        Setpoint, measured speed, controller feedback (Smith ``y_fb``), rps (C log).
    speed_true : ndarray
        True motor speed at the plant tick of the sample, rps.
    duty, duty_ref : ndarray
        C duty and shadow reference duty, model PWM counts (0..255); ``duty_ref`` NaN without reference.
    duty_board, duty_ref_board : ndarray of int
        The same in board PWM counts (-1 without reference).
    u_ref : ndarray
        The reference PI output before rounding, board counts (NaN without):
        where ``duty_board`` and ``duty_ref_board`` differ, its distance to the
        rounding boundary shows the quantisation event.
    fb_ref : ndarray
        The reference's feedback ``y_fb`` (rps; NaN without).
    rtt_est, rtt_ref : ndarray
        RTT estimate of the C controller (s, log) and of the reference (NaN without).
    rtt_true : ndarray
        True round trip of the frame (s): realised uplink delay of the sensor
        frame + realised downlink delay of the control frame answering it
        (``wncs.sim.network.Network.round_trip_at`` of the tick for exchanged frames).
    status : ndarray of int
        Status byte of the sensor frame.
    trace_t, trace_speed, trace_duty : ndarray
        Motor speed (rps) and applied duty (model counts) at every event that
        changed or read the motor (ticks, duty changes).
    counters : dict
        Includes ``motor_stops`` (failsafe stops), ``actuations`` (duties the plant applied on
        control frames), ``applied_corrupt`` and ``applied_stale`` (see ``_audit_actuations``).
    meta : dict
        Includes ``actuation_t`` (s, when the plant applied each control duty) and ``outages``.
    """

    t: np.ndarray
    sample: np.ndarray
    t_sample: np.ndarray
    r: np.ndarray
    y: np.ndarray
    fb: np.ndarray
    speed_true: np.ndarray
    duty: np.ndarray
    duty_ref: np.ndarray
    duty_board: np.ndarray
    duty_ref_board: np.ndarray
    u_ref: np.ndarray
    fb_ref: np.ndarray
    rtt_est: np.ndarray
    rtt_ref: np.ndarray
    rtt_true: np.ndarray
    status: np.ndarray
    trace_t: np.ndarray
    trace_speed: np.ndarray
    trace_duty: np.ndarray
    counters: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)



def decode_frames(frames: np.ndarray, name: str, protocol=PROTOCOL) -> dict:
    """The fields of the ``name`` frames among a node's frame records, by field name (int64 arrays)."""
    m = protocol.message(name)
    sel = frames[frames["id"] == m.id]
    out = {"t_ms": sel["t_ms"].astype(np.int64), "loop": sel["loop"].astype(np.int64)}
    pl = sel["payload"].astype(np.int64)
    for f, off in m.offsets():
        v = np.zeros(len(sel), dtype=np.int64)
        for b in range(f.size):
            v |= pl[:, off + b] << (8 * b)
        out[f.name] = v
    return out


def parse_log(text: str, spec: tuple, role: str) -> tuple[dict, dict]:
    """A node's log output as columns by field name: the printed integers and their engineering values.

    Parameters
    ----------
    text : str
        Everything the node wrote to its log port.
    spec : tuple of wncs.firmware.logformat.LogField
        The project's log columns (its manifest).
    role : str
        The role the header lines must name.

    Returns
    -------
    raw : dict
        Column name (``speed_crps``) -> int64 array.
    values : dict
        Quantity (``speed_rps``) -> the column in its unit (:meth:`LogField.in_unit`).
    """
    names = [f.name for f in spec]
    rows = []
    for line in text.splitlines():
        if not line:
            continue
        if line.startswith("#"):
            hdr = parse_log_header(line)
            if hdr is None or hdr[0] != role or list(hdr[1]) != names:
                raise WncsError(f"the {role} node logged an unexpected header {line!r}; regenerate its sources")
            continue
        rows.append(line)
    if rows:
        arr = np.array(",".join(rows).split(","), dtype=np.int64)
        if arr.size != len(rows) * len(names):
            raise WncsError(f"the {role} node's log has lines with other than {len(names)} fields")
        arr = arr.reshape(len(rows), len(names))
    else:
        arr = np.zeros((0, len(names)), dtype=np.int64)
    raw = {n: arr[:, i] for i, n in enumerate(names)}
    return raw, {f.quantity: f.in_unit(raw[f.name]) for f in spec}


def _match_in_order(keys: list, targets: list, missing: str) -> np.ndarray:
    """Index into ``targets`` of each of ``keys`` (greedy, in order): the first equal target after the last match.

    Targets no key matches are skipped; a key with no target left raises ``WncsError(missing)``.
    """
    idx = np.empty(len(keys), dtype=np.int64)
    j, nt = 0, len(targets)
    for i, key in enumerate(keys):
        while j < nt and targets[j] != key:
            j += 1
        if j >= nt:
            raise WncsError(missing)
        idx[i] = j
        j += 1
    return idx


def _match(accepted_samples: np.ndarray, accepted_t: np.ndarray, frame_samples: np.ndarray,
           frame_t: np.ndarray) -> np.ndarray:
    """Index into the frames of each logged sample (greedy, in order, same sample and ``millis()``).

    Frames the controller read without logging them (rejected by its parser, late frames of a sample
    it had predicted, early frames of a released burst) are skipped.
    """
    return _match_in_order(list(zip(accepted_samples.tolist(), accepted_t.tolist())),
                           list(zip(frame_samples.tolist(), frame_t.tolist())),
                           "internal: a logged controller sample has no matching frame (host layer out of step)")


def _match_answers(down_log: list, samples: np.ndarray, t_ms: np.ndarray) -> np.ndarray:
    """Index into the downlink's frames of the control frame of each logged sample (greedy, in order).

    The control frames of predicted samples (``wncs_ctrl_on_time``) have no log line and are skipped.
    """
    m = PROTOCOL.message("control")
    off = 2 + dict((f.name, o) for f, o in m.offsets())["answer"]
    sent = [(rec.sent[off], int(rec.t_send * 1000.0)) for rec in down_log]
    return _match_in_order(list(zip(samples.tolist(), t_ms.tolist())), sent,
                           "internal: a logged controller sample has no control frame (host layer out of step)")


def _reference_rows(ref, frames: dict, loop_ms: list) -> list:
    """Run the float reference in shadow over every ``loop()`` of the C controller, in order.

    ``loop_ms``: the ``millis()`` of each loop(), ``-millis() - 1`` for one that had link bytes waiting
    (the sketch checks for an overdue frame only when none waits). Per loop: the overdue check
    (``on_time``), the sensor frames the C parser accepted in it (its mod-256 sample window, restarted
    with the link watchdog, mirrored here), the watchdog (``on_loop``). Returns ``(duty, tau_ms, u,
    y_fb)`` of every step that sent a control frame answering a received sample (the C log's lines).
    """
    by_loop: dict[int, list[int]] = {}
    for j, lp in enumerate(frames["loop"].tolist()):
        by_loop.setdefault(lp, []).append(j)
    smp, cnt, echo = frames["sample"].tolist(), frames["counts"].tolist(), frames["echo"].tolist()
    hold, st, tms = frames["hold_ms"].tolist(), frames["status"].tolist(), frames["t_ms"].tolist()
    tagged = "index" in frames
    if tagged:
        index, session = frames["index"].tolist(), frames["session"].tolist()
    last = None
    follow = None  # authenticated link: (session, index) of the last frame accepted (wncs_node.c ctrl_auth)
    boot = PROTOCOL.bit("sensor", "status", "boot")
    rows = []
    for L, t in enumerate(loop_ms, start=1):
        if t >= 0:
            ref.on_time(t)
        else:
            t = -t - 1
        for j in by_loop.get(L, ()):
            if tagged:
                if follow is not None and session[j] == follow[0]:
                    d = (index[j] - follow[1]) & 0xFFFFFFFF
                    if d == 0 or d > (127 if ref.link_up else 0x7FFFFFFF):
                        continue  # the controller's window past the last authenticated frame rejects it
                elif follow is not None and ref.link_up and not st[j] & boot:
                    continue      # another session while the link is up: refused
                follow = (session[j], index[j])
            elif last is not None and not 1 <= ((smp[j] - last) & 0xFF) <= 127:
                continue  # the C parser's sample window rejects it (duplicate, stale)
            last = smp[j]
            d = ref.on_sensor(smp[j], cnt[j], echo[j], hold[j], st[j], tms[j])
            if d is not None and not ref.last["held"]:
                rows.append((d, ref.last["tau_ms"], ref.last["u"], ref.last["y_fb"]))
        up = ref.link_up
        if not ref.on_loop(t) and up:
            last = None   # the watchdog re-initialises the C parser (an authenticated controller keeps its session)
    return rows


def _audit_actuations(applied: list, plant_frames: np.ndarray, down_log: list, stopped: np.ndarray,
                      ts_ms: int) -> dict:
    """Check every duty the plant applied on a control delivery against what the controller sent.

    For each PWM write caused by a control delivery, the frame applied is the last CRC-valid
    control frame the plant read in that ``loop()`` whose (clamped) duty is the one written.
    It is *corrupt* if no control frame the controller sent has its bytes (a corrupted frame that
    passed the CRC), and *stale* if it answers a plant sample sent before the last failsafe stop
    preceding the write (a stale actuation).

    Returns
    -------
    dict
        ``actuations``, ``corrupt``, ``stale`` (counts).
    """
    ctl = decode_frames(plant_frames, "control")
    m = PROTOCOL.message("control")
    payloads = [bytes(x) for x in plant_frames["payload"][plant_frames["id"] == m.id][:, :m.payload_len].tolist()]
    by_loop: dict[int, list[int]] = {}
    for i, lp in enumerate(ctl["loop"].tolist()):
        by_loop.setdefault(lp, []).append(i)
    sent = {rec.sent[2:2 + m.payload_len] for rec in down_log}
    # ticks where a failsafe stop began (STOPPED set, not set on the tick before)
    st = np.asarray(stopped) != 0
    stop_ticks = np.flatnonzero(st & ~np.concatenate([[False], st[:-1]]))
    corrupt = stale = 0
    q12_max = 4095
    for lp, t, q12 in applied:
        cand = by_loop.get(lp, [])
        pick = [i for i in cand if min(int(ctl["duty"][i]), q12_max) == q12] or cand
        if not pick:
            continue
        i = pick[-1]
        if payloads[i] not in sent:
            corrupt += 1
            continue
        last_tick = int(math.floor(t * 1000.0 / ts_ms + 1e-9)) - 1  # the last sample sent before t
        k = last_tick - ((last_tick - int(ctl["answer"][i])) % 256)
        before = stop_ticks[stop_ticks <= last_tick]
        if before.size and k < int(before[-1]):
            stale += 1
    return {"actuations": len(applied), "corrupt": corrupt, "stale": stale}


_FAULT_BITS = tuple((PROTOCOL.bit("sensor", "status", f"fault_{m.value}"), m.code) for m in MotorFault if m.code)


def status_fault(status: int) -> int:
    """The fault code of a sensor frame's status byte (wncs_status_fault)."""
    return next((code for bit, code in _FAULT_BITS if status & bit), 0)


def step_time_counters(log: dict) -> dict:
    """The controller's own loop() time from its log's last line (wncs_steptime.h): ``controller_step_max_us``,
    its longest loop since reset, and ``controller_overruns``, the loops over the design's overrun limit
    (both 0 on the host emulator, whose clock stands still within a loop; the chip's on simavr)."""
    if "step_max_us" not in log or not len(log["step_max_us"]):
        return {}
    return {"controller_step_max_us": int(log["step_max_us"][-1]), "controller_overruns": int(log["overruns"][-1])}


def status_fault_counters(statuses) -> dict:
    """:func:`fault_counters` of the sensor frames' status bytes (what the plant sent)."""
    return fault_counters(np.array([status_fault(int(b)) for b in statuses], dtype=np.int64))


def fault_counters(codes) -> dict:
    """``fault_samples`` (samples with a latched motor fault) and ``fault`` (the first one's name, or none)."""
    codes = np.asarray(codes, dtype=np.int64)
    hit = np.flatnonzero(codes)
    return {"fault_samples": int(hit.size), "fault": MotorFault.name_of(int(codes[hit[0]])) if hit.size else
            MotorFault.NONE.value}


def assemble(raw: dict, cfg, design: dict, nodes: list, ts_ms: int, log_spec: tuple) -> SimResult:
    """The :class:`SimResult` of a run (``cfg``: its :class:`wncs.sim.cosim.SimConfig`; ``log_spec``: the
    log columns of the logging node's manifest)."""
    pwm_max = raw["pwm_max"]
    scale = MODEL_FULL_SCALE / pwm_max
    tick_speed = np.asarray(raw["tick_speed"], dtype=float)
    tr = raw["trace"]
    trace = (np.asarray(tr[0], float), np.asarray(tr[1], float), np.asarray(tr[2], float))
    nan = np.nan
    if raw["single_board"]:
        log, val = parse_log(raw["log"], log_spec, Role.WIRED)
        t_ms = log["t_ms"]
        n = len(t_ms)
        k = (t_ms // ts_ms) - 1
        duty_b = log["duty"]
        duty_ref_b = np.full(n, -1, dtype=np.int64)
        duty_ref = np.full(n, nan)
        u_ref = np.full(n, nan)
        if cfg.reference:
            ref = ReferenceController(design, ControllerKind.WIRED, board=cfg.controller_board or cfg.board)
            counts = raw["tick_counts"]
            out = []
            for kk, tm in zip(k.tolist(), t_ms.tolist()):
                out.append((ref.on_tick(counts[kk], tm), ref.last["u"]))
            duty_ref_b = np.array([o[0] for o in out], dtype=np.int64)
            u_ref = np.array([o[1] for o in out], dtype=float)
            duty_ref = duty_ref_b * scale
        y = val["speed_rps"]
        return SimResult(
            t=val["t_s"], sample=k, t_sample=(k + 1) * ts_ms / 1000.0, r=val["setpoint_rps"], y=y, fb=y,
            speed_true=tick_speed[k], duty=duty_b * scale, duty_ref=duty_ref, duty_board=duty_b,
            duty_ref_board=duty_ref_b, u_ref=u_ref, fb_ref=y if cfg.reference else np.full(n, nan), rtt_est=np.zeros(n), rtt_ref=np.full(n, nan), rtt_true=np.zeros(n),
            status=np.zeros(n, dtype=np.int64), trace_t=trace[0], trace_speed=trace[1], trace_duty=trace[2],
            counters={"samples": n, "sat_events": nodes[0].sat_events, "ticks_missed": nodes[0].ticks_missed,
                      **fault_counters(log["fault"])},
            meta={"network": "wired (single board)", "pwm_max": pwm_max, "ts": ts_ms / 1000.0},
        )

    plant, ctrl = nodes
    net = raw["net"]
    log, val = parse_log(raw["log"], log_spec, Role.CONTROLLER)
    t_ms = log["t_ms"]
    n = len(t_ms)
    proto = protocol_for(design)
    frames = decode_frames(ctrl.frames(), "sensor", proto)
    idx = _match(log["sample"], t_ms, frames["sample"], frames["t_ms"])
    fr = {key: v[idx] for key, v in frames.items()}
    # plant tick of each sample: k = s + 256 m, the latest with tick time (k + 1) Ts <= t
    s = log["sample"]
    m = np.floor_divide(t_ms // ts_ms - 1 - s, 256)
    k = s + 256 * m
    up_log, down_log = net.uplink.log, net.downlink.log
    up_delay = np.array([rec.t_arrival - rec.t_send for rec in up_log])
    down_delay = np.array([rec.t_arrival - rec.t_send for rec in down_log])
    if len(up_delay) != len(tick_speed):
        raise WncsError("internal: frames sent do not match the samples (host layer out of step)")
    rtt_true = up_delay[k] + down_delay[_match_answers(down_log, s, t_ms)] if n else np.zeros(0)
    duty_b = log["duty"]
    duty_ref_b = np.full(n, -1, dtype=np.int64)
    duty_ref = np.full(n, nan)
    rtt_ref = np.full(n, nan)
    u_ref = np.full(n, nan)
    fb_ref = np.full(n, nan)
    if cfg.reference:
        kind = ControllerKind(cfg.controller)
        ref = ReferenceController(design, kind, cfg.delay_model if kind.predictor else None,
                                  cfg.delay if kind.fixed_delay else None, board=cfg.controller_board or cfg.board)
        rows = _reference_rows(ref, frames, raw["ctrl_loop_ms"])
        if len(rows) != n:
            raise WncsError(f"internal: the float reference stepped {len(rows)} times where the C controller "
                            f"logged {n} steps")
        a = np.array(rows, dtype=float).reshape(-1, 4)
        duty_ref_b = a[:, 0].astype(np.int64)
        duty_ref = duty_ref_b * scale
        rtt_ref = a[:, 1] / 1000.0
        u_ref = a[:, 2]
        fb_ref = a[:, 3]
    sensor = proto.message("sensor")
    st_off = 2 + dict((f.name, o) for f, o in sensor.offsets())["status"]
    stopped_bit = PROTOCOL.bit("sensor", "status", "stopped")
    sent = np.frombuffer(b"".join(rec.sent for rec in up_log), dtype=np.uint8).reshape(-1, sensor.frame_len)
    stopped = int(np.count_nonzero(sent[:, st_off] & stopped_bit))
    audit = _audit_actuations(raw["applied"], plant.frames(), down_log, sent[:, st_off] & stopped_bit, ts_ms)
    stops = int(np.count_nonzero(np.diff(np.concatenate([[0], (sent[:, st_off] & stopped_bit) != 0]).astype(int)) == 1))
    cc, pc = ctrl.counters(), plant.counters()
    us, ds = net.uplink.stats, net.downlink.stats
    counters = {
        "samples": n,
        "ticks": int(len(tick_speed)),
        "frames_lost_up": us.frames_lost + us.frames_outage,
        "frames_lost_down": ds.frames_lost + ds.frames_outage,
        "frames_lost": us.frames_lost + us.frames_outage + ds.frames_lost + ds.frames_outage,
        "bits_flipped": us.bits_flipped + ds.bits_flipped,
        "bytes_dropped": us.bytes_dropped + ds.bytes_dropped,
        "controller_link": cc,
        "plant_link": pc,
        "controller_rejected": int(len(frames["sample"]) - n),
        # frames the parsers dropped (bad header or CRC), apart from the controller's rejections above
        "parser_errors": sum(c["bad_header"] + c["bad_crc"] for c in (cc, pc)),
        "stopped_samples": stopped,
        "motor_stops": stops,
        "actuations": audit["actuations"],
        "applied_corrupt": audit["corrupt"],
        "applied_stale": audit["stale"],
        "sat_events_controller": ctrl.sat_events,
        "sat_events_plant": plant.sat_events,
        **status_fault_counters(sent[:, st_off]),
        **step_time_counters(log),
    }
    return SimResult(
        t=val["t_s"], sample=k, t_sample=(k + 1) * ts_ms / 1000.0, r=val["setpoint_rps"],
        y=val["speed_rps"], fb=val["fb_rps"], speed_true=tick_speed[k], duty=duty_b * scale, duty_ref=duty_ref, duty_board=duty_b,
        duty_ref_board=duty_ref_b, u_ref=u_ref, fb_ref=fb_ref, rtt_est=val["rtt_s"], rtt_ref=rtt_ref, rtt_true=rtt_true,
        status=fr["status"], trace_t=trace[0], trace_speed=trace[1], trace_duty=trace[2], counters=counters,
        meta={"network": net.describe(), "pwm_max": pwm_max, "ts": ts_ms / 1000.0,
              "actuation_t": np.array([a[1] for a in raw["applied"]], dtype=float),
              "outages": [list(iv) for iv in sorted({tuple(iv) for ch in (net.uplink, net.downlink)
                                                     if ch.outage is not None
                                                     for iv in ch.outage.intervals_until(float(cfg.duration))})]},
    )
