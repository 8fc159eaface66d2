"""A geared DC bus servo with its firmware PID loop, carrying its load from the multibody model.

Physics (SI, at the output shaft unless said otherwise):

- motor: ``i = (V·u − Kt·N·ω)/R`` (inductance neglected: L/R ≪ the 1 ms firmware period),
  limited to ±``current_limit_A``; back-EMF constant = torque constant (SI);
- output torque ``η·N·Kt·i``; inertia ``J_load + N²·J_rotor`` (the rotor reflected through the
  gear ratio: Pinocchio's *armature*);
- friction: viscous ``b·ω``, Coulomb ``τ_c·sign(ω)``, static ``τ_s`` (stick while the net
  drive stays below it);
- load gravity ``A·sin(θ + φ)`` from Pinocchio (exact for one revolute joint of a rigid load);
- firmware: a discrete PID (Eq. 14) at ``Ts`` on the encoder's quantised position, duty
  saturated to ±1 with conditional-integration anti-windup, a PWM deadband; the host's command
  reaches the loop after ``latency_s``.

The closed loop is a discrete-time system at the firmware's sample instants. Between them the
duty is held (ZOH) and the plant is linear in each regime (current-limited or not), so each
step uses the exact ZOH solution (the same matrices ``scipy.signal.cont2discrete`` gives; a test
checks). :func:`simulate` runs it for a batch of parameter sets at once (tuning and
identification evaluate many); :func:`build_closed_loop_nlsys` wraps the same update as a
python-control discrete ``nlsys`` for ``input_output_response``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from .._toml import Reader, open_versioned
from ..errors import InputError


class ServoModelError(InputError):
    """A servo model file is malformed or non-physical."""


@dataclass(frozen=True)
class ServoParameters:
    """Physical parameters of a bus servo (SI)."""

    supply_voltage_V: float
    resistance_ohm: float
    torque_constant_Nm_A: float
    gear_ratio: float
    gear_efficiency: float
    rotor_inertia_kgm2: float
    viscous_friction_Nms_rad: float
    coulomb_friction_Nm: float
    static_friction_Nm: float
    current_limit_A: float
    pwm_deadband: float
    encoder_counts: int
    sample_period_s: float
    latency_s: float

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ServoModelError(None, f"parameters.{f.name}", f"must be a finite number, got {v!r}")
        positive = ("supply_voltage_V", "resistance_ohm", "torque_constant_Nm_A", "gear_ratio", "rotor_inertia_kgm2",
                    "current_limit_A", "sample_period_s")
        for n in positive:
            if getattr(self, n) <= 0:
                raise ServoModelError(None, f"parameters.{n}", f"must be > 0, got {getattr(self, n)}")
        for n in ("viscous_friction_Nms_rad", "coulomb_friction_Nm", "static_friction_Nm", "pwm_deadband", "latency_s"):
            if getattr(self, n) < 0:
                raise ServoModelError(None, f"parameters.{n}", f"must be >= 0, got {getattr(self, n)}")
        if not 0 < self.gear_efficiency <= 1:
            raise ServoModelError(None, "parameters.gear_efficiency", f"must be in (0, 1], got {self.gear_efficiency}")
        if self.static_friction_Nm < self.coulomb_friction_Nm:
            raise ServoModelError(None, "parameters.static_friction_Nm", "must be >= coulomb_friction_Nm (static friction is the larger)")
        if self.pwm_deadband >= 1:
            raise ServoModelError(None, "parameters.pwm_deadband", f"must be < 1 (full duty), got {self.pwm_deadband}")
        if int(self.encoder_counts) != self.encoder_counts or self.encoder_counts < 2:
            raise ServoModelError(None, "parameters.encoder_counts", f"must be an integer >= 2, got {self.encoder_counts}")

    # Lumped quantities ------------------------------------------------------------------
    @property
    def torque_per_duty_Nm(self) -> float:
        """k_v: output torque at stall per unit duty, N·m."""
        return self.gear_efficiency * self.gear_ratio * self.torque_constant_Nm_A * self.supply_voltage_V / self.resistance_ohm

    @property
    def emf_damping_Nms_rad(self) -> float:
        """b_e: back-EMF damping seen at the output, N·m·s/rad."""
        return self.gear_efficiency * self.gear_ratio**2 * self.torque_constant_Nm_A**2 / self.resistance_ohm

    @property
    def armature_kgm2(self) -> float:
        """Rotor inertia reflected to the output (Pinocchio's armature), kg·m^2."""
        return self.gear_ratio**2 * self.rotor_inertia_kgm2

    @property
    def max_torque_Nm(self) -> float:
        """Current-limited output torque, N·m."""
        return self.gear_efficiency * self.gear_ratio * self.torque_constant_Nm_A * self.current_limit_A

    @property
    def stall_torque_Nm(self) -> float:
        """Output torque at stall with full duty and no current limit, N·m (= k_v)."""
        return self.torque_per_duty_Nm

    @property
    def no_load_speed_rad_s(self) -> float:
        """Output speed at full duty without friction or load, rad/s."""
        return self.supply_voltage_V / (self.gear_ratio * self.torque_constant_Nm_A)

    @property
    def resolution_rad(self) -> float:
        return 2 * math.pi / self.encoder_counts


@dataclass(frozen=True)
class FirmwareScale:
    """SI value of one firmware unit of each gain, and the gain registers' format."""

    kp_unit: float
    ki_unit: float
    kd_unit: float
    register_bits: int = 16
    register_scale: float = 100.0
    source: str = ""

    def to_firmware(self, kp: float, ki: float, kd: float) -> dict[str, float]:
        return {"Kp": kp / self.kp_unit, "Ki": ki / self.ki_unit, "Kd": kd / self.kd_unit}

    def to_registers(self, kp: float, ki: float, kd: float) -> dict[str, int | None]:
        """Register values (firmware gain x ``register_scale``, rounded); None where a value
        does not fit an unsigned ``register_bits`` register."""
        top = 2**self.register_bits - 1
        out = {}
        for k, v in self.to_firmware(kp, ki, kd).items():
            r = int(round(v * self.register_scale))
            out[k] = r if 0 <= r <= top else None
        return out

    def from_firmware(self, kp: float, ki: float, kd: float) -> tuple[float, float, float]:
        return kp * self.kp_unit, ki * self.ki_unit, kd * self.kd_unit


@dataclass(frozen=True)
class ServoModel:
    """A servo model file: parameters, their sources, the firmware units, provenance."""

    model: str
    parameters: ServoParameters
    sources: dict[str, str]
    firmware: FirmwareScale
    provenance: dict = field(default_factory=dict)
    path: str | None = None
    register_map: str | None = None
    """The bus register map file of this servo model (absolute path), if it has one."""
    ratings: dict = field(default_factory=dict)
    """Optional ratings ``{name: (value, source)}``: ``rated_torque_Nm``, ``continuous_torque_Nm``,
    ``rated_speed_rad_s`` (SI), what the envelope checks hold the motion to."""

    def rating(self, name: str, file=None, field_name: str = "") -> float:
        """A rating's value; :class:`ServoModelError` naming the servo file when it has none."""
        if name not in self.ratings:
            raise ServoModelError(self.path, f"ratings.{name}", f"missing: {field_name or 'a requirement'} needs it")
        return self.ratings[name][0]

    def with_parameters(self, **values) -> "ServoModel":
        return replace(self, parameters=replace(self.parameters, **values))


def load_servo_model(path: str | Path) -> ServoModel:
    """Load a servo model TOML; every parameter is ``{value = ..., source = "..."}``."""
    path = Path(path)
    doc, r = open_versioned(path, ServoModelError, {"model", "parameters", "firmware", "provenance", "register_map", "ratings"})
    pt = r.table("parameters")
    names = [f.name for f in fields(ServoParameters)]
    Reader(path, pt, "parameters.", ServoModelError).allow(set(names))
    values, sources = {}, {}
    for n in names:
        if n not in pt:
            raise ServoModelError(path, f"parameters.{n}", "missing")
        entry = pt[n]
        if not isinstance(entry, dict):
            raise ServoModelError(path, f"parameters.{n}", "must be { value = ..., source = \"...\" }")
        er = Reader(path, entry, f"parameters.{n}.", ServoModelError)
        er.allow({"value", "source", "std"})
        values[n] = er.int("value") if n == "encoder_counts" else er.float("value")
        src = er.str("source")
        if not src.strip():
            raise ServoModelError(path, f"parameters.{n}.source", "say where the value comes from")
        sources[n] = src
    try:
        params = ServoParameters(**values)
    except InputError as e:
        raise ServoModelError(path, e.field, e.reason) from None
    ft = Reader(path, r.table("firmware"), "firmware.", ServoModelError)
    ft.allow({"kp_unit", "ki_unit", "kd_unit", "register_bits", "register_scale", "source"})
    scale = {}
    for n in ("kp_unit", "ki_unit", "kd_unit", "register_scale"):
        v = ft.float(n, 100.0 if n == "register_scale" else Reader._REQUIRED)
        if v <= 0:
            raise ServoModelError(path, f"firmware.{n}", f"must be > 0, got {v}")
        scale[n] = v
    bits = ft.int("register_bits", 16)
    if not 1 <= bits <= 32:
        raise ServoModelError(path, "firmware.register_bits", f"must be 1..32, got {bits}")
    fw = FirmwareScale(scale["kp_unit"], scale["ki_unit"], scale["kd_unit"], bits, scale["register_scale"], ft.str("source", ""))
    prov = r.table("provenance", default={})
    rmap = r.str("register_map", default=None)
    if rmap is not None:
        rp = (path.parent / rmap).resolve()
        if not rp.is_file():
            raise ServoModelError(path, "register_map", f"register map file {rmap!r} not found (looked for {rp})")
        rmap = str(rp)
    ratings = {}
    rt = Reader(path, r.table("ratings", default={}), "ratings.", ServoModelError)
    rt.allow(set(RATINGS))
    for n in rt.t:
        if not isinstance(rt.t[n], dict):
            raise ServoModelError(path, f"ratings.{n}", "must be { value = ..., source = \"...\" }")
        er = Reader(path, rt.t[n], f"ratings.{n}.", ServoModelError)
        er.allow({"value", "source"})
        v = er.float("value")
        if v <= 0:
            raise ServoModelError(path, f"ratings.{n}.value", f"must be > 0, got {v}")
        src = er.str("source")
        if not src.strip():
            raise ServoModelError(path, f"ratings.{n}.source", "say where the value comes from")
        ratings[n] = (v, src)
    return ServoModel(r.str("model"), params, sources, fw, dict(prov), str(path), rmap, ratings)


RATINGS = ("rated_torque_Nm", "continuous_torque_Nm", "rated_speed_rad_s")
"""Ratings a servo model file may carry (``[ratings]``), SI."""


def save_servo_model(model: ServoModel, path: str | Path) -> Path:
    """Write a servo model TOML (atomically), with sources and provenance."""
    from .._io import write_text

    def q(s):
        return '"' + str(s).replace("\\", "\\\\").replace('"', '\\"') + '"'

    lines = ["# Servo model written by headdesign. SI units (see headdesign/servo/model.py).", "schema_version = 1", f"model = {q(model.model)}"]
    if model.register_map:
        import os

        rel = os.path.relpath(Path(model.register_map).resolve(), Path(path).resolve().parent)
        lines.append(f"register_map = {q(Path(rel).as_posix())}")
    lines += ["", "[parameters]"]
    for f in fields(ServoParameters):
        v = getattr(model.parameters, f.name)
        val = str(int(v)) if f.name == "encoder_counts" else repr(float(v))
        lines.append(f"{f.name} = {{ value = {val}, source = {q(model.sources.get(f.name, 'unknown'))} }}")
    fw = model.firmware
    lines += ["", "[firmware]", f"kp_unit = {fw.kp_unit!r}", f"ki_unit = {fw.ki_unit!r}", f"kd_unit = {fw.kd_unit!r}",
              f"register_bits = {fw.register_bits}", f"register_scale = {fw.register_scale!r}", f"source = {q(fw.source)}"]
    if model.ratings:
        lines += ["", "[ratings]"] + [f"{k} = {{ value = {v!r}, source = {q(src)} }}" for k, (v, src) in model.ratings.items()]
    lines += ["", "[provenance]"]
    for k, v in model.provenance.items():
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            lines.append(f"{k} = {v!r}")
        elif isinstance(v, list):
            lines.append(f"{k} = [{', '.join(q(x) for x in v)}]")
        else:
            lines.append(f"{k} = {q(v)}")
    return write_text(path, "\n".join(lines) + "\n")


# --------------------------------------------------------------------------------------------
# The load
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ServoLoad:
    """What the servo's output shaft carries, from the multibody model.

    Attributes:
        joint: Joint name.
        inertia_kgm2: Load inertia about the joint axis (CRBA diagonal at the posture).
        gravity_amplitude_Nm, gravity_phase_rad: gravity torque ``A·sin(θ + φ)`` the servo must
            supply to hold the joint at angle θ (other joints fixed).
        source: Where it comes from.
    """

    joint: str
    inertia_kgm2: float
    gravity_amplitude_Nm: float = 0.0
    gravity_phase_rad: float = 0.0
    source: str = ""

    def gravity_Nm(self, theta):
        return self.gravity_amplitude_Nm * np.sin(np.asarray(theta) + self.gravity_phase_rad)


def compute_servo_load(head, joint: str, q=None, source: str = "") -> ServoLoad:
    """The load of ``joint`` from a Pinocchio model at posture ``q`` (default neutral).

    J is the CRBA diagonal entry; the gravity torque of a single revolute joint with the others
    fixed is exactly ``A sin(θ + φ)``, identified from ``computeGeneralizedGravity`` at two angles.
    """
    import pinocchio as pin

    q = head.neutral() if q is None else np.asarray(q, dtype=float).copy()
    iv, iq = head.v_index(joint), head.q_index(joint)
    M = pin.crba(head.model, head.data, q)
    J = float(M[iv, iv])
    g = []
    for th in (0.0, math.pi / 2):
        qq = q.copy()
        qq[iq] = th
        g.append(float(pin.computeGeneralizedGravity(head.model, head.data, qq)[iv]))
    A = math.hypot(g[0], g[1])
    phi = math.atan2(g[0], g[1]) if A > 0 else 0.0
    return ServoLoad(joint, J, A, phi, source or f"Pinocchio model {head.name!r}")


# --------------------------------------------------------------------------------------------
# Simulation
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Gains:
    """PID gains in SI: Kp duty/rad, Ki duty/(rad·s), Kd duty·s/rad."""

    kp: float
    ki: float
    kd: float

    UNITS = "SI: Kp duty/rad, Ki duty/(rad·s), Kd duty·s/rad (duty = PWM fraction)"


@dataclass
class StepResponse:
    """A simulated (or logged) response. Arrays are (K,) or (K, B) for a batch."""

    t_s: np.ndarray
    command_rad: np.ndarray
    position_rad: np.ndarray
    measured_rad: np.ndarray
    duty: np.ndarray
    current_A: np.ndarray


def _broadcast(B, *arrays):
    return [np.broadcast_to(np.asarray(a, dtype=float), (B,)).astype(float) for a in arrays]


def zoh_coefficients(b, J, Ts):
    """Exact one-sample solution of ``J·ω̇ = w − b·ω``, ``θ̇ = ω`` with w held:
    ``θ' = θ + c1·ω + c2·w``, ``ω' = c3·ω + c4·w``. Broadcasts; ``b = 0`` by its limit."""
    b = np.asarray(b, dtype=float)
    a = b / J
    small = a * Ts < 1e-9
    a_safe = np.where(small, 1.0, a)
    b_safe = np.where(small, 1.0, b)
    e = np.exp(-a_safe * Ts)
    c1 = np.where(small, Ts, (1 - e) / a_safe)
    c2 = np.where(small, Ts**2 / (2 * J), (Ts - (1 - e) / a_safe) / b_safe)
    c3 = np.where(small, 1.0, e)
    c4 = np.where(small, Ts / J, (1 - e) / b_safe)
    return c1, c2, c3, c4


def zoh_step(theta, omega, w, b, J, Ts):
    """One exact sample of ``J·ω̇ = w − b·ω`` (see :func:`zoh_coefficients`)."""
    c1, c2, c3, c4 = zoh_coefficients(b, J, Ts)
    return theta + c1 * omega + c2 * w, c3 * omega + c4 * w


_PARAM_NAMES = tuple(f.name for f in fields(ServoParameters))
_LOAD_NAMES = ("inertia_kgm2", "gravity_amplitude_Nm", "gravity_phase_rad")


@dataclass
class _Loop:
    """Constants of a batch of closed loops, arrays (B,)."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    p: dict
    J: np.ndarray
    kv: np.ndarray
    be: np.ndarray
    q: np.ndarray
    gA: np.ndarray
    gphi: np.ndarray
    Ts: float
    coef_free: tuple = ()
    coef_limited: tuple = ()


def _make_loop(params, load, gains, B: int | None = None) -> _Loop:
    P = params if isinstance(params, dict) else {n: getattr(params, n) for n in _PARAM_NAMES}
    L = load if isinstance(load, dict) else {n: getattr(load, n) for n in _LOAD_NAMES}
    kp, ki, kd = (np.asarray(g, dtype=float) for g in gains)
    if B is None:
        B = int(np.prod(np.broadcast_shapes(kp.shape, ki.shape, kd.shape, *[np.shape(P[n]) for n in _PARAM_NAMES],
                                            *[np.shape(L[n]) for n in _LOAD_NAMES]) or (1,)))
    kp, ki, kd = _broadcast(B, kp, ki, kd)
    p = dict(zip(_PARAM_NAMES, _broadcast(B, *[P[n] for n in _PARAM_NAMES])))
    Jl, gA, gphi = _broadcast(B, *[L[n] for n in _LOAD_NAMES])
    Ts = p["sample_period_s"]
    if not np.allclose(Ts, Ts[0]):
        raise ValueError("a batch must share one sample period")
    N, Kt, R, eta, V = p["gear_ratio"], p["torque_constant_Nm_A"], p["resistance_ohm"], p["gear_efficiency"], p["supply_voltage_V"]
    J = Jl + N**2 * p["rotor_inertia_kgm2"]
    be = eta * N**2 * Kt**2 / R
    Ts0 = float(Ts[0])
    b = p["viscous_friction_Nms_rad"]
    return _Loop(kp, ki, kd, p, J, eta * N * Kt * V / R, be, 2 * np.pi / p["encoder_counts"], gA, gphi, Ts0,
                 zoh_coefficients(b + be, J, Ts0), zoh_coefficients(b, J, Ts0))


def _loop_step(c: _Loop, theta, omega, integ, e_prev, r, jitter=0.0):
    """One firmware sample of a batch of closed loops.

    Returns (theta, omega, integ, e) after the sample and (y, duty, current) during it."""
    p = c.p
    y = np.round((theta + jitter) / c.q) * c.q
    e = r - y
    d = (e - e_prev) / c.Ts
    integ_new = integ + e * c.Ts
    u_raw = c.kp * e + c.ki * integ_new + c.kd * d
    windup = (np.abs(u_raw) > 1.0) & (np.sign(u_raw) == np.sign(e))
    integ = np.where(windup, integ, integ_new)
    u = np.minimum(np.maximum(c.kp * e + c.ki * integ + c.kd * d, -1.0), 1.0)
    u_eff = np.where(np.abs(u) < p["pwm_deadband"], 0.0, u)
    N, Kt, R = p["gear_ratio"], p["torque_constant_Nm_A"], p["resistance_ohm"]
    i0 = (p["supply_voltage_V"] * u_eff - Kt * N * omega) / R
    limited = np.abs(i0) > p["current_limit_A"]
    i = np.minimum(np.maximum(i0, -p["current_limit_A"]), p["current_limit_A"])
    tau_g = c.gA * np.sin(theta + c.gphi)
    # Drive torque is affine in omega in each regime: w - b_reg * omega.
    w_drive = np.where(limited, p["gear_efficiency"] * N * Kt * p["current_limit_A"] * np.sign(i0), c.kv * u_eff)
    moving = np.abs(omega) > 1e-12
    net_at_rest = w_drive - tau_g  # on a body at rest there is no viscous or EMF term
    stuck = ~moving & (np.abs(net_at_rest) <= p["static_friction_Nm"])
    fric = np.where(moving, p["coulomb_friction_Nm"] * np.sign(omega), p["coulomb_friction_Nm"] * np.sign(net_at_rest))
    w = w_drive - tau_g - fric
    c1, c2, c3, c4 = (np.where(limited, cl, cf) for cl, cf in zip(c.coef_limited, c.coef_free))
    th_new, om_new = theta + c1 * omega + c2 * w, c3 * omega + c4 * w
    # Kinetic friction cannot reverse the motion within a sample: the body stops.
    reversed_ = moving & (np.sign(om_new) != np.sign(omega))
    om_new = np.where(reversed_ | stuck, 0.0, om_new)
    th_new = np.where(stuck, theta, th_new)
    return th_new, om_new, integ, e, y, u, i


def _settled_start(c: _Loop, command0):
    """Settled state before the step: (position, integrator). With integral action the
    integrator holds gravity at the command; without it the servo sags until Kp·e holds it."""
    hold = c.gA * np.sin(command0 + c.gphi) / c.kv  # duty that holds gravity
    has_i = c.ki > 0
    integ = np.where(has_i, hold / np.where(has_i, c.ki, 1.0), 0.0)
    sag = np.where(~has_i & (c.kp > 0), hold / np.where(c.kp > 0, c.kp, 1.0), 0.0)
    return command0 - sag, integ


def delay_command(command, latency_s_or_params, Ts: float | None = None):
    """The command as the firmware loop sees it: ``latency`` later, rounded up to a sample.

    ``command`` is (K,) or (K, B); the latency a float, an array (B,), or ServoParameters."""
    if isinstance(latency_s_or_params, ServoParameters):
        lat, Ts = latency_s_or_params.latency_s, latency_s_or_params.sample_period_s
    else:
        lat = latency_s_or_params
    cmd = np.asarray(command, dtype=float)
    one = cmd.ndim == 1
    cmd2 = cmd[:, None] if one else cmd
    K, B = cmd2.shape
    delay = np.broadcast_to(np.ceil(np.asarray(lat, float) / Ts - 1e-9).astype(int), (B,))
    rows = np.arange(K)[:, None] - delay[None, :]
    seen = np.where(rows >= 0, cmd2[np.clip(rows, 0, K - 1), np.arange(B)], cmd2[0])
    return seen[:, 0] if one else seen


def simulate(params: ServoParameters | dict, load: ServoLoad | dict, gains, command_rad,
             theta0_rad=None, noise_rad: float = 0.0, rng=None) -> StepResponse:
    """Closed-loop response of a batch of servos to a command trajectory.

    Args:
        params: Servo parameters, or a dict of arrays (B,) with the same field names (batched).
        load: The load, or a dict of arrays ``inertia_kgm2``, ``gravity_amplitude_Nm``,
            ``gravity_phase_rad``.
        gains: (kp, ki, kd) in SI, each a float or an array (B,).
        command_rad: Host command at each firmware sample, (K,) or (K, B); it reaches the loop
            ``latency_s`` later (rounded up to a sample).
        theta0_rad: The command the servo has settled at before the run (default: the first
            command); with integral action it rests there, without it it sags under gravity.
        noise_rad: Standard deviation of encoder jitter added before quantisation.

    Returns:
        :class:`StepResponse` with arrays (K, B).
    """
    cmd = np.asarray(command_rad, dtype=float)
    if cmd.ndim == 1:
        cmd = cmd[:, None]
    c = _make_loop(params, load, gains)
    B = max(cmd.shape[1], c.kp.shape[0])
    if c.kp.shape[0] != B:
        c = _make_loop(params, load, gains, B)
    K = cmd.shape[0]
    cmd = np.broadcast_to(cmd, (K, B))
    r_seen = delay_command(cmd, c.p["latency_s"], c.Ts)
    theta0 = cmd[0].copy() if theta0_rad is None else np.broadcast_to(np.asarray(theta0_rad, float), (B,)).copy()
    theta, integ = _settled_start(c, theta0)
    omega = np.zeros(B)
    rng = rng if rng is not None else np.random.default_rng(0)
    out = {k: np.empty((K, B)) for k in ("theta", "y", "u", "i")}
    e_prev = r_seen[0] - np.round(theta / c.q) * c.q
    for k in range(K):
        jitter = rng.normal(0.0, noise_rad, B) if noise_rad > 0 else 0.0
        out["theta"][k] = theta
        theta, omega, integ, e_prev, out["y"][k], out["u"][k], out["i"][k] = _loop_step(c, theta, omega, integ, e_prev, r_seen[k], jitter)
    t = np.arange(K) * c.Ts
    return StepResponse(t, np.asarray(cmd, float), out["theta"], out["y"], out["u"], out["i"])


def step_command(amplitude_rad: float, t_end_s: float, Ts: float, start_rad: float = 0.0, t_step_s: float = 0.01) -> np.ndarray:
    """A step command sampled at the firmware period: ``start`` then ``start + amplitude``."""
    t = np.arange(int(round(t_end_s / Ts)) + 1) * Ts
    return np.where(t >= t_step_s - 1e-12, start_rad + amplitude_rad, start_rad)


# --------------------------------------------------------------------------------------------
# Linearised loop (python-control)
# --------------------------------------------------------------------------------------------
def build_plant_tf(params: ServoParameters, load: ServoLoad):
    """Continuous plant from duty to output angle, linearised (no friction, no saturation,
    gravity linearised away): ``k_v / (s (J s + b + b_e))``, as a python-control TransferFunction."""
    import control as ct

    J = load.inertia_kgm2 + params.armature_kgm2
    return ct.tf([params.torque_per_duty_Nm], [J, params.viscous_friction_Nms_rad + params.emf_damping_Nms_rad, 0.0])


def build_pid_tf(gains: Gains, Ts: float):
    """The firmware's discrete PID: backward-Euler integral, backward-difference derivative."""
    import control as ct

    z = ct.tf([1.0, 0.0], [1.0], Ts)
    return gains.kp + gains.ki * Ts * z / (z - 1) + gains.kd * (z - 1) / (Ts * z)


def build_plant_dtf(params: ServoParameters, load: ServoLoad):
    """The ZOH discretisation of :func:`build_plant_tf` at the firmware period."""
    import control as ct

    return ct.c2d(build_plant_tf(params, load), params.sample_period_s, method="zoh")


def build_loop_tf(params: ServoParameters, load: ServoLoad, gains: Gains, plant_dtf=None):
    """Open loop L(z) = C(z)·G(z), G the ZOH discretisation of the plant (pass it to reuse)."""
    Gd = plant_dtf if plant_dtf is not None else build_plant_dtf(params, load)
    return build_pid_tf(gains, params.sample_period_s) * Gd


def build_closed_loop_nlsys(params: ServoParameters, load: ServoLoad, gains: Gains):
    """The nonlinear closed loop as a python-control discrete-time ``nlsys``.

    Input: the command as the loop sees it (rad; delay it by the latency first). States: θ,
    ω, integrator, previous error. Outputs: θ and the measured (quantised) θ. The update is
    the same sample step as :func:`simulate`'s.
    """
    import control as ct

    c = _make_loop(params, load, (gains.kp, gains.ki, gains.kd), 1)

    def updfcn(t, x, u, params_):
        theta, omega, integ, e_prev = (np.array([v]) for v in x)
        th, om, integ, e, *_ = _loop_step(c, theta, omega, integ, e_prev, np.atleast_1d(u)[:1])
        return np.array([th[0], om[0], integ[0], e[0]])

    def outfcn(t, x, u, params_):
        theta, omega, integ, e_prev = (np.array([v]) for v in x)
        *_, y, duty, current = _loop_step(c, theta, omega, integ, e_prev, np.atleast_1d(u)[:1])
        return np.array([x[0], y[0], duty[0], current[0]])

    return ct.nlsys(updfcn, outfcn, dt=c.Ts, states=["theta", "omega", "integral", "e_prev"], inputs=["command"],
                    outputs=["theta", "measured", "duty", "current"], name="servo_closed_loop")


def initial_state(params: ServoParameters, load: ServoLoad, gains: Gains, command0_rad: float) -> np.ndarray:
    """The settled state :func:`simulate` starts from, for :func:`build_closed_loop_nlsys`."""
    c = _make_loop(params, load, (gains.kp, gains.ki, gains.kd), 1)
    th, integ = _settled_start(c, np.array([command0_rad]))
    e0 = command0_rad - np.round(th[0] / c.q[0]) * c.q[0]
    return np.array([th[0], 0.0, integ[0], e0])
