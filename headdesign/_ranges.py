"""The physical range of every numeric input, one per quantity, shared by every input kind.

Every number a file or flag gives is checked against its quantity's range by the one reader
(:class:`headdesign._toml.Reader` ``float``/``int``/``vector`` with ``within=``, the CSV reader
:func:`headdesign._csv.numeric_rows` with ``ranges=``), before any numerics see it: a finite but
absurd value (1e300 m, a 1e12 eye-separation fixation) is bad input naming its file and field,
never a traceback, a warning or a hang deep in numpy or scipy.

Each range is wide enough for any real head a mechanical engineer would build — a hobby servo
to an industrial one, a head of a few grams to tens of kilograms — and narrow enough that the
numerics never see an absurd value. The justification of each is beside it; the README's field
tables give the same ranges beside the fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Range:
    """A closed (or, where ``lo_open``/``hi_open``, open-ended) interval of a quantity in
    ``unit``."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False

    def __contains__(self, v) -> bool:
        if not math.isfinite(v):
            return False
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def text(self) -> str:
        """``in 0.01..300 m``, ``> 0 and at most 1`` ..."""
        u = f" {self.unit}" if self.unit else ""
        lo, hi = _num(self.lo), _num(self.hi)
        if not self.lo_open and not self.hi_open:
            return f"in {lo}..{hi}{u}"
        left = f"> {lo}" if self.lo_open else f">= {lo}"
        right = f"< {hi}" if self.hi_open else f"<= {hi}"
        return f"{left} and {right}{u}"

    def reason(self, v) -> str:
        """The error's reason for a value outside the range."""
        return f"must be {self.text()}, got {_num(v)}"

    def scaled(self, k: float, unit: str) -> "Range":
        """The same range in another unit (``k`` > 0: one of this range's units in the new)."""
        return Range(self.lo * k, self.hi * k, unit, self.lo_open, self.hi_open)


def _num(v) -> str:
    """``v`` as short as it reads, but never rounded: ``%g`` when that gives ``v`` back, else
    the shortest text that does (``1000001``, not ``1e+06``, which would look in range)."""
    if isinstance(v, int) and not isinstance(v, bool):
        return str(v)
    g = f"{v:g}"
    try:
        if float(g) == v:
            return g
    except (TypeError, ValueError):
        return g
    f = float(v)
    return str(int(f)) if f.is_integer() and abs(f) < 1e16 else repr(f)


DEG = math.pi / 180

# ---------------------------------------------------------------------------- parts and layout
MASS_KG = Range(1e-4, 100.0, "kg")
"""A part's mass: a tenth of a gram (a lens cap, a screw) to 100 kg (more than a whole
industrial pan-tilt head)."""
HEAD_MASS_KG = Range(1e-4, 1000.0, "kg")
"""A whole head's mass (a requirement's budget): seven parts of at most 100 kg, rounded up."""
PART_SIZE_M = Range(1e-4, 2.0, "m")
"""A part's bounding box edge, a frame's bar or bracket thickness: 0.1 mm (a shim, a flex
cable) to 2 m (beyond any head's part)."""
PART_OFFSET_M = Range(-2.0, 2.0, "m")
"""A point of a part from its box centre (CoM, optical centre): within the largest part."""
TRAVEL_M = Range(0.0, 1.0, "m")
"""A pose module's ± travel: none (a fixed mount) to 1 m (a linear axis, not a pose module)."""
LAYOUT_M = Range(1e-3, 2.0, "m")
"""A layout length (pan offset, shaft heights): 1 mm to 2 m, the size of the largest head."""
CALIBRATION_DISTANCE_M = Range(0.05, 5.0, "m")
"""A calibration target (rings, board) ahead of the tilt axis: 5 cm (closer, no lens
focuses) to 5 m (farther, the 8 x 11 board of 15 mm squares is under 2 px a square at 532 px)."""
DENSITY_KG_M3 = Range(1.0, 25000.0, "kg/m^3")
"""A part's material: aerogel (about 1 kg/m³) to osmium (22,590 kg/m³)."""
INERTIA_KGM2 = Range(-1000.0, 1000.0, "kg·m^2")
"""An element of a part's inertia tensor: 100 kg at 2 m is 400 kg·m²; the tensor's positive
definiteness and triangle inequality are checked beside."""

# ---------------------------------------------------------------------------- angles and motions
JOINT_ANGLE_DEG = Range(-720.0, 720.0, "deg")
"""A joint or servo angle (ranges, profile angles, locks, readouts, postures): two turns either
way, a multi-turn servo's range; every head joint lies within one."""
JOINT_ANGLE_RAD = JOINT_ANGLE_DEG.scaled(DEG, "rad")
SPEED_DEG_S = Range(0.01, 1e5, "deg/s")
"""A profile's joint speed: 0.01 deg/s (a slow scan) to 1e5 deg/s (1745 rad/s, beyond any
servo's output and a human saccade's 700 deg/s)."""
ACCEL_DEG_S2 = Range(0.01, 1e7, "deg/s^2")
"""A profile's joint acceleration: up to 1e7 deg/s² (a saccade peaks near 4e4 deg/s²)."""
JERK_DEG_S3 = Range(0.01, 1e10, "deg/s^3")
"""A profile's jerk: up to 1e10 deg/s³ (a 1e7 deg/s² acceleration reached in a millisecond)."""
MOTION_TIME_S = Range(0.0, 600.0, "s")
"""A time within a motion (a ramp, an overrun, a waypoint, a profile CSV's ``t_s``, a dwell):
at most 10 minutes, the longest motion of a study (at the 1 ms sampling of every study, 600,000
samples a joint; a longer duty cycle repeats)."""
MOTION_DURATION_S = Range(1e-3, 600.0, "s")
"""A whole motion, ramp time or step test: a millisecond to 10 minutes (see ``MOTION_TIME_S``)."""
LOG_TIME_S = Range(-600.0, 600.0, "s")
"""A step log's time (from its step): a step test of up to 10 minutes either side."""
GAZE_SHIFT_S = Range(1e-3, 10.0, "s")
"""An optimal gaze shift: a millisecond (faster than any servo moves a camera; a human saccade
takes 20-200 ms) to 10 s (a slow pan)."""
FIXATION_M = Range(-300.0, 300.0, "m")
"""A fixation point's coordinate in the head's frame: a camera focuses between centimetres and
a few hundred metres (the distance ahead is checked beside)."""
EYE_SEPARATIONS = Range(-5000.0, 5000.0, "eye separations")
"""A coordinate of a fixation point in the paper's frame (seed 002): 300 m at the human 63 mm
is 4,800 separations; beyond, the two gazes are parallel to 0.01 deg."""
TILE_SEPARATIONS = Range(0.01, 10000.0, "eye separations")
"""A lookup-table tile's edge: a hundredth of a separation to the working volume's size."""
SAMPLE_STEP_S = Range(1e-4, 0.1, "s")
"""A study's sampling step: a tenth of the 1 kHz firmware period to 100 ms (coarser misses a
saccade's peak)."""

# ---------------------------------------------------------------------------- servos
TORQUE_NM = Range(1e-4, 1e4, "N·m")
"""A servo torque (stall, rating): a micro servo's 0.01 N·m to an industrial drive's kN·m."""
SIGNED_TORQUE_NM = Range(-1e4, 1e4, "N·m")
"""A torque with its sign (gravity amplitude, the paper's readouts)."""
FRICTION_NM = Range(0.0, 1e4, "N·m")
"""A friction torque at the output: none to the largest servo torque."""
VISCOUS_NMS_RAD = Range(0.0, 1e3, "N·m·s/rad")
"""Viscous friction at the output: 1e3 N·m·s/rad stalls a 1e4 N·m servo at 10 rad/s."""
SPEED_RAD_S = Range(1e-3, 1e4, "rad/s")
"""A servo's output speed (no-load, rated): 0.06 deg/s to 1e4 rad/s (a motor's speed)."""
SUPPLY_V = Range(1.0, 1000.0, "V")
"""A bus supply: a 3.3 V micro servo to a 600 V industrial drive bus."""
RESISTANCE_OHM = Range(1e-3, 1e4, "ohm")
"""A motor winding: milliohms (a large motor) to kiloohms (a tiny coreless one)."""
TORQUE_CONSTANT_NM_A = Range(1e-5, 100.0, "N·m/A")
"""A motor's torque constant: a 6 mm coreless motor's 1e-4 N·m/A to a torque motor's tens."""
GEAR_RATIO = Range(1.0, 1e5, "")
"""Output = motor / ratio: direct drive to a five-stage train (harmonic drives reach 1:160)."""
GEAR_EFFICIENCY = Range(0.01, 1.0, "")
"""A gearbox's efficiency: a self-locking worm's 0.2 to a lossless 1 (0.01: nothing moves)."""
ROTOR_INERTIA_KGM2 = Range(1e-12, 1.0, "kg·m^2")
"""A motor's rotor: a 6 mm coreless rotor's 1e-10 kg·m² to an industrial motor's 1e-2."""
CURRENT_A = Range(1e-3, 1e3, "A")
"""A current limit: a milliamp to a kiloamp."""
SIGNED_CURRENT_A = Range(-1e3, 1e3, "A")
"""A logged motor current."""
DEADBAND = Range(0.0, 1.0, "duty", hi_open=True)
"""An H-bridge deadband, a duty below full."""
DUTY = Range(-1.0, 1.0, "duty")
"""A logged PWM duty (±1 is full)."""
ENCODER_COUNTS = Range(2, 2**32, "counts/rev")
"""An encoder: 2 counts to a 32-bit multi-turn register (industrial encoders have 2^23-2^26)."""
FIRMWARE_PERIOD_S = Range(1e-6, 1.0, "s")
"""A firmware loop period: a 1 MHz current loop to a 1 Hz loop."""
LATENCY_S = Range(0.0, 1.0, "s")
"""Host command to the loop: none to a second."""
GAIN_UNIT = Range(1e-6, 1e6, "")
"""The SI value of one firmware unit of a gain: six decades either way of 1 duty/rad."""
REGISTER_SCALE = Range(1e-3, 1e6, "")
"""Register value = firmware gain x scale: a thousandth to six decimals."""
RAW_COUNT_SCALE = Range(1e-9, 1e6, "SI")
"""The SI value of one raw count of a register: a 32-bit position's 1.5e-9 rad to 1e6."""
GAIN = Range(0.0, 1e6, "SI")
"""A PID gain in SI (duty/rad, duty/(rad·s), duty·s/rad): 1e6 duty/rad
saturates the duty at 1 µrad, finer than a 22-bit encoder's count."""
FIRMWARE_GAIN = Range(0.0, 1e6, "firmware units")
"""A PID gain in the firmware's units (a PID study's ``paper_gains``, as the paper prints
them): the same six decades as ``GAIN``."""
LOAD_INERTIA_KGM2 = Range(1e-9, 1e3, "kg·m^2")
"""A servo's load: a bare output horn's 1e-9 kg·m² to 100 kg at 3 m."""
PHASE_RAD = Range(-2 * math.pi, 2 * math.pi, "rad")
"""A gravity phase: one turn either way."""
STEP_AMPLITUDE_DEG = Range(1e-3, 360.0, "deg")
"""A tuning step: a thousandth of a degree (under one count of a 16-bit encoder) to a turn."""
BAND_DEG = Range(1e-4, 45.0, "deg")
"""A settling band: under one count of a 22-bit encoder to 45 deg."""
STEP_TIME_S = Range(1e-3, 60.0, "s")
"""A simulated step's window or hold: a millisecond to a minute (60,000 firmware samples)."""
PHASE_MARGIN_DEG = Range(0.0, 180.0, "deg")
GAIN_MARGIN_DB = Range(0.0, 60.0, "dB")
NOISE_COUNTS = Range(0.0, 100.0, "counts")
"""Synthetic encoder jitter: none to 100 counts (a step log that noisy has no step to fit)."""
SCALE_FACTOR = Range(0.01, 100.0, "")
"""A hidden truth's factor on a nominal parameter: two decades either way."""
RELATIVE_TOLERANCE = Range(1e-9, 1.0, "")
"""A relative tolerance of a fit or recovery: 1e-9 to 100 %."""

# ---------------------------------------------------------------------------- cameras and gaze
FOCAL_PX = Range(10.0, 1e5, "px")
"""A focal length in pixels: a fisheye's (under 200 px at 640 px) to a telephoto's 1e5 px."""
DISTORTION = Range(-10.0, 10.0, "")
"""An OpenCV distortion coefficient: real lenses have |k| under 1 (fisheyes a few); beyond 10
the model folds the image."""
NOISE_GREY = Range(0.0, 32.0, "grey levels")
"""Sensor noise σ of an 8-bit image: 0.5-5 in normal light, 25 at extreme gain; beyond 32 (an
eighth of the range) no checkerboard corner is found."""
BLUR_PX = Range(0.0, 20.0, "px")
"""Gaussian blur σ: beyond 20 px a 15 mm square at 0.25 m (32 px) is gone."""
BOARD_SQUARE_MM = Range(1.0, 200.0, "mm")
"""A calibration board's square: a board square is millimetres (1 mm, a microscope target,
to 200 mm, a wall poster)."""
GAZE_DEPTH_M = Range(0.3, 300.0, "m")
"""A scene's depth: the nearest the study's cameras focus (0.3 m) to a few hundred metres."""
CAMERA_ROTATION_DEG = Range(-15.0, 15.0, "deg")
"""A camera's rotation on its module, per axis: the calibration board must stay in view."""
CAMERA_OFFSET_MM = Range(-50.0, 50.0, "mm")
"""An optical centre off its frame, per axis: the pose module's reach."""
SERVO_ZERO_DEG = Range(-40.0, 40.0, "deg")
"""A servo's zero error: the ring search of Fig. 8 covers ±40 deg."""
COMMAND_DEG = Range(-90.0, 90.0, "deg")
"""A calibration image's joint command: within ±90 deg, where a camera still sees ahead."""

# ---------------------------------------------------------------------------- requirements
POWER_W = Range(1e-6, 1e4, "W")
"""A holding-power budget: a microwatt to 10 kW (an industrial drive's holding losses)."""
ENERGY_J = Range(1e-6, 1e5, "J")
"""A gaze shift's energy budget: a microjoule to 100 kJ."""
ERROR_ANGLE_DEG = Range(1e-6, 180.0, "deg")
"""An angle error limit (steady state, gaze): a microdegree to half a turn."""
CLEARANCE_M = Range(0.0, 1.0, "m")
"""A clearance limit between two parts: 0 (touching allowed) to a metre (a head's size)."""
TOLERANCE_OFFSET_M = Range(0.0, 0.1, "m")
"""A manufacturing ± tolerance on a CoM or a placement: a tolerance is millimetres; 10 cm is
the head's size."""

# ---------------------------------------------------------------------------- counts
SEED = Range(0, 2**63 - 1, "")
"""A random seed: any non-negative 63-bit integer."""
