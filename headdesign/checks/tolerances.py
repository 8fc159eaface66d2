"""Manufacturing tolerances of an envelope check, and the Monte Carlo draw of part variations.

Each placed part varies independently, uniform within its ± bound: its mass (the shape kept),
its centre of mass within it, and its placement on its link. Joint placements stay nominal
(moving a joint is another kinematic structure: see the sweep).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._frozen import freeze_fields
from .. import _ranges as R
from .._toml import Reader
from ..design import COMPONENTS
from ..errors import StudyError


@dataclass(frozen=True)
class Tolerances:
    """The ``[tolerances]`` of an envelope file: the Monte Carlo run and the ± bounds.

    Attributes:
        samples, seed: Monte Carlo samples and the generator's seed.
        step_samples: How many of the samples (after the nominal) the step responses of the
            tuned gains are simulated for.
        mass_rel: ``{component or "default": bound}`` relative mass tolerance (shape kept); a URDF
            design's parts are its links, keyed by link name.
        com_offset_m: ``{component or "default": bound}`` CoM shift within the part, m.
        assembly_offset_m: ``{component or "default": bound}`` shift of the part on its link, m.
        camera_rotation_rad, camera_offset_m, servo_zero_rad: the gaze budget's bounds: each
            camera's rotation per axis and its optical centre's offset per axis relative to its
            frame, each servo's zero (defaults: the largest the paper found, Table 1 and Sec.
            6.2.2: 3.42 deg, 20.42 mm, 26.2 deg, rounded up).
    """

    samples: int
    seed: int
    step_samples: int
    mass_rel: dict
    com_offset_m: dict
    assembly_offset_m: dict
    camera_rotation_rad: float = math.radians(3.5)
    camera_offset_m: float = 0.020
    servo_zero_rad: float = math.radians(27.0)

    def __post_init__(self):
        freeze_fields(self)

    def of(self, table: dict, component: str) -> float:
        return table.get(component, table.get("default", 0.0))


def read_tolerances(path, t, names=COMPONENTS) -> Tolerances:
    """Parse a ``[tolerances]`` table; its per-part bounds are keyed by ``default`` or one of
    ``names`` (the catalogue's components; a URDF design's links too). Raises :class:`StudyError`."""
    r = Reader(path, t, "tolerances.", StudyError)
    r.allow({"samples", "seed", "step_samples", "mass_rel", "com_offset_m", "assembly_offset_m", "camera_rotation_deg", "camera_offset_mm",
             "servo_zero_deg"})
    gaze = {}
    for key, default, hi, scale in (("camera_rotation_deg", 3.5, 15.0, math.pi / 180), ("camera_offset_mm", 20.0, 50.0, 1e-3),
                                    ("servo_zero_deg", 27.0, 40.0, math.pi / 180)):
        v = r.float(key, default)
        if not 0 <= v <= hi:
            raise StudyError(path, f"tolerances.{key}", f"a +- bound in 0..{hi:g} (what the calibration covers), got {v:g}")
        gaze[key] = v * scale
    # samples: any count the machine's memory holds (refused by the memory check before a run)
    samples, seed, steps = r.int("samples", 1000), r.int("seed", 0, within=R.SEED), r.int("step_samples", 100)
    for k, v in (("samples", samples), ("seed", seed), ("step_samples", steps)):
        if v < 0:
            raise StudyError(path, f"tolerances.{k}", f"must be >= 0, got {v}")
    tables = {}
    for key in ("mass_rel", "com_offset_m", "assembly_offset_m"):
        tt = r.table(key, default={})
        rr = Reader(path, tt, f"tolerances.{key}.", StudyError)
        rr.allow(set(names) | {"default"})
        vals = {}
        for c in tt:
            v = rr.float(c) if key == "mass_rel" else rr.float(c, within=R.TOLERANCE_OFFSET_M)
            if v < 0:
                raise StudyError(path, f"tolerances.{key}.{c}", f"a tolerance is a +- bound, >= 0; got {v}")
            if key == "mass_rel" and v >= 1:
                raise StudyError(path, f"tolerances.{key}.{c}", f"a mass tolerance of +-{v:.0%} allows zero or negative masses")
            vals[c] = v
        tables[key] = vals
    return Tolerances(samples, seed, steps, tables["mass_rel"], tables["com_offset_m"], tables["assembly_offset_m"],
                      gaze["camera_rotation_deg"], gaze["camera_offset_mm"], gaze["servo_zero_deg"])


@dataclass(frozen=True)
class ToleranceSamples:
    """Part variations of N designs (the arguments of :meth:`InertialBasis.dynamic_parameters`).

    Attributes:
        mass_scale: (N, P) factor on each part's mass.
        com_offset_m: (N, P, 3) CoM shift of each part in its component frame, m.
        assembly_offset_m: (N, P, 3) shift of each part on its link, m.
    """

    mass_scale: np.ndarray
    com_offset_m: np.ndarray
    assembly_offset_m: np.ndarray

    def __post_init__(self):
        freeze_fields(self)


def sample_tolerances(basis, tol: Tolerances, n: int, rng) -> ToleranceSamples:
    """Draw ``n`` designs (uniform within each +- tolerance, each part independently); row 0
    of the result is the nominal design, then the samples."""
    P = len(basis.names)
    mr = np.array([tol.of(tol.mass_rel, c) for c in basis.components])
    cr = np.array([tol.of(tol.com_offset_m, c) for c in basis.components])
    ar = np.array([tol.of(tol.assembly_offset_m, c) for c in basis.components])
    s = 1.0 + rng.uniform(-1.0, 1.0, (n, P)) * mr
    co = rng.uniform(-1.0, 1.0, (n, P, 3)) * cr[None, :, None]
    ao = rng.uniform(-1.0, 1.0, (n, P, 3)) * ar[None, :, None]
    return ToleranceSamples(np.vstack([np.ones((1, P)), s]), np.vstack([np.zeros((1, P, 3)), co]), np.vstack([np.zeros((1, P, 3)), ao]))


def split_samples(mc: ToleranceSamples, size: int) -> list[ToleranceSamples]:
    """Consecutive chunks of at most ``size`` designs."""
    n = mc.mass_scale.shape[0]
    return [ToleranceSamples(mc.mass_scale[i:i + size], mc.com_offset_m[i:i + size], mc.assembly_offset_m[i:i + size]) for i in range(0, n, size)]
