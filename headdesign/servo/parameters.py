"""The parameters of a geared DC bus servo, its firmware's gain units, and its ratings (SI).

A :class:`ServoModel` is what a servo model file holds (:mod:`headdesign.servo.model_file`
reads and writes it): :class:`ServoParameters` with the source of each, the
:class:`FirmwareScale` of the gains, provenance, the register map file and optional ratings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

from .._frozen import freeze_fields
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

    def __post_init__(self):
        freeze_fields(self)

    def rating(self, name: str, file=None, field_name: str = "") -> float:
        """A rating's value; :class:`ServoModelError` naming the servo file when it has none."""
        if name not in self.ratings:
            raise ServoModelError(self.path, f"ratings.{name}", f"missing: {field_name or 'a requirement'} needs it")
        return self.ratings[name][0]

    def with_parameters(self, **values) -> "ServoModel":
        return replace(self, parameters=replace(self.parameters, **values))


RATINGS = ("rated_torque_Nm", "continuous_torque_Nm", "rated_speed_rad_s")
"""Ratings a servo model file may carry (``[ratings]``), SI."""
