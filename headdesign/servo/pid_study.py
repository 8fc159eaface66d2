"""The PID study (``kind = "pid"``): tune the servos of one design against their loads (its three
joints; a URDF design's mapped roles, two for a pan-tilt unit).

Each joint gets its own servo model file and its own load from the design's Pinocchio model
(CRBA inertia, gravity). Both tuners run for every servo; the optimizer's gains are selected
when they meet the spec, else the paper procedure's if those do, else the better of the two
(with the margin by which it misses). The paper's printed gains are simulated through the
model file's firmware scale table, for comparison only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._shared import once
from .._frozen import freeze_fields
from .. import _ranges as R
from .._toml import Reader, read_toml
from ..design import load_design
from ..dynamics import build_head_model
from ..errors import StudyError
from .linear import build_loop_tf
from .model_file import load_servo_model
from .parameters import ServoModel
from .servo_load import ServoLoad, compute_servo_load
from .simulate import Gains
from .step_metrics import StepSpec
from .tune import TuneOutcome, check_robustness, run_side_by_side, step_response, tune_optimizer, tune_paper_procedure, verify

JOINTS = ("left_pan", "right_pan", "tilt")


def environment() -> dict:
    """The versions the tuning ran on: the optimizer's optimum moves between scipy releases
    (a local optimum of a nonlinear simulation), so a shipped tuning says where it was made."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for dist in ("numpy", "scipy", "control", "pin"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = None
    return out


@dataclass(frozen=True)
class PidStudy:
    path: Path
    title: str
    design: Path
    servos: dict[str, Path]
    """The servo model file of each joint the design has (its :attr:`joints`)."""
    spec: dict[str, StepSpec]
    printed_gains_firmware: dict[str, tuple[float, float, float]]
    """The gains the paper prints, per joint, in the firmware's units (``[paper_gains]``)."""
    optimizer: dict
    figure: str
    joints: tuple[str, ...] = JOINTS
    """The design's joints, in :data:`JOINTS` order (a pan-tilt unit's two)."""

    def __post_init__(self):
        freeze_fields(self)


def load_pid_study(path: Path, doc: dict) -> PidStudy:
    r = Reader(path, doc, "", StudyError)
    r.allow({"schema_version", "kind", "title", "figure", "design", "servos", "spec", "paper_gains", "optimizer"})
    design_file = r.existing_file("design", "design file")
    design = load_design(design_file)
    joints = tuple(j for j in JOINTS if j in design.roles)
    # A joint the study names no servo for takes the one its design file names (a URDF design's
    # [model] servos); a catalogue design names none.
    own = dict(getattr(design, "servos", {}))
    sv = Reader(path, r.table("servos") if not own else r.table("servos", default={}), "servos.", StudyError)
    sv.allow(set(joints))
    servos = {}
    for j in joints:
        if j in sv.t:
            servos[j] = path.parent / sv.str(j)
        elif j in own:
            servos[j] = own[j]
        else:
            raise StudyError(path, f"servos.{j}", "missing: name the servo model file of every joint"
                                                  + (" (the design file names none for it)" if own else ""))
    for j, p in servos.items():
        if not p.is_file():
            raise StudyError(path, f"servos.{j}", f"servo model file {p} not found")
    st = r.table("spec", default={})
    sr = Reader(path, st, "spec.", StudyError)
    sr.allow({"amplitude_deg", "band_deg", "duration_s", "hold_s", "min_phase_margin_deg", "min_gain_margin_db", "postures_deg"})
    base = dict(amplitude_rad=math.radians(sr.float("amplitude_deg", 20.0, within=R.STEP_AMPLITUDE_DEG)),
                band_rad=math.radians(sr.float("band_deg", 0.022, within=R.BAND_DEG)),
                duration_s=sr.float("duration_s", 0.8, within=R.STEP_TIME_S), hold_s=sr.float("hold_s", 0.3, within=R.STEP_TIME_S),
                min_phase_margin_deg=sr.float("min_phase_margin_deg", 45.0, within=R.PHASE_MARGIN_DEG),
                min_gain_margin_db=sr.float("min_gain_margin_db", 6.0, within=R.GAIN_MARGIN_DB))
    for k in ("amplitude_rad", "band_rad", "duration_s", "hold_s"):
        if base[k] <= 0:
            raise StudyError(path, f"spec.{k.replace('_rad', '_deg')}", f"must be > 0, got {sr.t.get(k.replace('_rad', '_deg'))}")
    if base["hold_s"] >= base["duration_s"] - 0.01:
        raise StudyError(path, "spec.hold_s", "must leave time to settle before the hold window")
    pt = sr.table("postures_deg", default={})
    Reader(path, pt, "spec.postures_deg.", StudyError).allow(set(joints))
    spec = {}
    for j in joints:
        post = Reader(path, pt, "spec.postures_deg.", StudyError).vector(j, None, default=(0.0,), within=R.JOINT_ANGLE_DEG, max_len=100)
        if not post:
            raise StudyError(path, f"spec.postures_deg.{j}", "give at least one start angle")
        spec[j] = StepSpec(**base, postures_rad=tuple(math.radians(a) for a in post))
    pg = r.table("paper_gains", default={})
    Reader(path, pg, "paper_gains.", StudyError).allow(set(joints))
    printed = {}
    for j, g in pg.items():
        gr = Reader(path, g, f"paper_gains.{j}.", StudyError)
        gr.allow({"Kp", "Ki", "Kd"})
        printed[j] = (gr.float("Kp", within=R.FIRMWARE_GAIN), gr.float("Ki", within=R.FIRMWARE_GAIN),
                      gr.float("Kd", within=R.FIRMWARE_GAIN))
    opt = Reader(path, r.table("optimizer", default={}), "optimizer.", StudyError)
    opt.allow({"seed", "maxiter", "popsize"})
    for k, lo in (("seed", 0), ("maxiter", 1), ("popsize", 1)):
        if k in opt.t and (not isinstance(opt.t[k], int) or isinstance(opt.t[k], bool) or opt.t[k] < lo):
            raise StudyError(path, f"optimizer.{k}", f"must be an integer >= {lo}, got {opt.t[k]!r}")
    # differential evolution: popsize x 3 gains x (maxiter + 1) simulated steps per servo
    optimizer = {"seed": opt.int("seed", 0, within=R.SEED), "maxiter": opt.int("maxiter", 25, within=R.Range(1, 1000)),
                 "popsize": opt.int("popsize", 10, within=R.Range(1, 100))}
    return PidStudy(path, r.str("title", default=path.stem), design_file, servos, spec, printed, optimizer,
                    r.str("figure", default=f"{path.stem}.png"), joints)


def _miss_score(o: TuneOutcome) -> float:
    """How badly gains miss the spec: the sum of the numeric shortfalls, with a large penalty
    for a response that never settles in the window."""
    sh = o.shortfall()
    score = sum(v for v in sh.values() if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v))
    return score + (1e6 if sh.get("never_settles_in_window") else 0.0)


@dataclass
class ServoTuning:
    joint: str
    model: ServoModel
    load: ServoLoad
    procedure: TuneOutcome
    """The paper's tuning procedure (Sec. 6.2.1), automated on the model."""
    optimizer: TuneOutcome
    printed_gains: TuneOutcome | None = None
    """The gains the paper prints, run through the model (for comparison only)."""
    robustness: dict = field(default_factory=dict)

    @property
    def selected(self) -> TuneOutcome:
        if self.optimizer.meets_spec:
            return self.optimizer
        if self.procedure.meets_spec:
            return self.procedure
        return min((self.optimizer, self.procedure), key=_miss_score)


@dataclass
class PidResult:
    """Gains for the three servos of one design, both tuners, the paper's printed gains."""

    title: str
    design: str
    principle: str
    servos: dict[str, ServoTuning] = field(default_factory=dict)

    @property
    def meets_spec(self) -> bool:
        return all(s.selected.meets_spec for s in self.servos.values())

    def _outcome_dict(self, o: TuneOutcome, model: ServoModel) -> dict:
        g = o.gains
        w = o.worst_step
        return {
            "Kp": g.kp, "Ki": g.ki, "Kd": g.kd, "units": Gains.UNITS,
            "firmware": model.firmware.to_firmware(g.kp, g.ki, g.kd),
            "firmware_registers": model.firmware.to_registers(g.kp, g.ki, g.kd),
            "step": w.to_dict(o.spec),
            "steps": [s.to_dict(o.spec) for s in o.steps],
            "margins": {"phase_deg": o.margins["phase_deg"], "gain_db": o.margins["gain_db"], "closed_loop_stable": o.margins["closed_loop_stable"]},
            "meets_spec": o.meets_spec,
            "shortfall": o.shortfall(),
            "tuner": o.tuner,
            "robust_tuning": o.trace.get("robust"),
        }

    def to_dict(self) -> dict:
        out = {"schema_version": 1, "design": self.design, "assembly": self.principle, "title": self.title, "servos": {}, "meets_spec": self.meets_spec,
               "environment": environment()}
        for j, s in self.servos.items():
            d = self._outcome_dict(s.selected, s.model)
            d["load"] = {"inertia_kgm2": s.load.inertia_kgm2, "armature_kgm2": s.model.parameters.armature_kgm2,
                         "gravity_amplitude_Nm": s.load.gravity_amplitude_Nm, "gravity_phase_rad": s.load.gravity_phase_rad}
            d["servo_model"] = s.model.path
            sp = s.selected.spec
            d["spec"] = {"amplitude_rad": sp.amplitude_rad, "band_rad": sp.band_rad, "duration_s": sp.duration_s, "hold_s": sp.hold_s,
                         "t_step_s": sp.t_step_s, "min_phase_margin_deg": sp.min_phase_margin_deg,
                         "min_gain_margin_db": sp.min_gain_margin_db, "postures_rad": list(sp.postures_rad)}
            d["robustness"] = s.robustness
            d["tuners"] = {"paper": self._outcome_dict(s.procedure, s.model), "optimizer": self._outcome_dict(s.optimizer, s.model)}
            if s.printed_gains is not None:
                d["paper_gains_in_model"] = self._outcome_dict(s.printed_gains, s.model)
                d["paper_gains_in_model"]["firmware_scale_assumed"] = s.model.firmware.source
            out["servos"][j] = d
        return out

    def plot_steps(self):
        """Step responses of the selected gains (and the other tuner), zoomed on the ±band."""
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex="col")
        for c, (j, s) in enumerate(self.servos.items()):
            for o, style in ((s.optimizer, "-"), (s.procedure, "--")):
                for posture in o.spec.postures_rad:
                    t, th = step_response(s.model, s.load, o.gains, o.spec, posture)
                    rel = np.degrees(th - posture)
                    lab = f"{o.tuner} (from {math.degrees(posture):g}°)"
                    axes[0, c].plot(t, rel, style, label=lab)
                    axes[1, c].plot(t, rel - math.degrees(o.spec.amplitude_rad), style, label=lab)
            band = math.degrees(s.optimizer.spec.band_rad)
            axes[1, c].axhspan(-band, band, color="tab:green", alpha=0.15, label=f"±{band:g}° band")
            axes[1, c].set_ylim(-6 * band, 6 * band)
            axes[0, c].set_title(f"{j}: {'meets' if s.selected.meets_spec else 'MISSES'} the spec ({s.selected.tuner})", fontsize=9)
            axes[0, c].set_ylabel("step response (deg)")
            axes[1, c].set_ylabel("error to target (deg)")
            axes[1, c].set_xlabel("time (s)")
            for a in axes[:, c]:
                a.grid(True, alpha=0.3)
            axes[1, c].legend(fontsize=7, loc="lower right")
        fig.suptitle(f"{self.title}: {math.degrees(s.optimizer.spec.amplitude_rad):g}° steps, nonlinear model (python-control input_output_response)", fontsize=10)
        fig.tight_layout()
        return fig

    def plot_bode(self):
        """Open-loop Bode plots of the linearised loops with the selected gains."""
        import control as ct
        import matplotlib.pyplot as plt

        fig, (am, ph) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        w = np.logspace(0, math.log10(math.pi / 0.001) - 0.01, 400)
        for j, s in self.servos.items():
            L = build_loop_tf(s.model.parameters, s.load, s.selected.gains)
            mag, phase, om = ct.frequency_response(L, w)
            am.semilogx(om, 20 * np.log10(np.abs(mag)), label=f"{j} (PM {s.selected.margins['phase_deg']:.0f}°, GM {s.selected.margins['gain_db']:.1f} dB)")
            ph.semilogx(om, np.degrees(np.unwrap(phase)), label=j)
        am.axhline(0, color="k", lw=0.8)
        ph.axhline(-180, color="k", lw=0.8)
        am.set_ylabel("|L| (dB)")
        ph.set_ylabel("phase of L (deg)")
        ph.set_xlabel("frequency (rad/s)")
        am.set_title(f"{self.title}: open loop L = C(z)·G(z), selected gains", fontsize=10)
        am.legend(fontsize=8)
        for a in (am, ph):
            a.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        return fig


_TUNING_CACHE: dict = {}


def _tuning_key(model: ServoModel, load: ServoLoad, spec: StepSpec, optimizer: dict):
    return (model.parameters, model.firmware, load.inertia_kgm2, load.gravity_amplitude_Nm, load.gravity_phase_rad, spec,
            tuple(sorted(optimizer.items())))


def _tune_cached(model: ServoModel, load: ServoLoad, spec: StepSpec, optimizer: dict):
    """Both tuners for one (servo, load, spec); identical servos (the mirrored pans, the same
    pans in two designs) are tuned once per process."""
    key = _tuning_key(model, load, spec, optimizer)
    if key not in _TUNING_CACHE:
        _TUNING_CACHE[key] = once("servo_tuning", (key,), lambda: [(tune_paper_procedure(model, load, spec),
                                                                   tune_optimizer(model, load, spec, **optimizer))])[0]
    return _TUNING_CACHE[key]


def _tune_side_by_side(cases) -> None:
    """Tune the distinct (servo, load, spec, optimizer) ``cases`` not tuned yet side by side
    (:func:`headdesign.servo.tune.run_side_by_side`: the same gains as one after the other,
    their step simulations in one batch) into the cache :func:`_tune_cached` reads."""
    todo = {}
    for model, load, spec, optimizer in cases:
        key = _tuning_key(model, load, spec, optimizer)
        if key not in _TUNING_CACHE and key not in todo:
            todo[key] = (model, load, spec, optimizer)
    if len(todo) < 2:
        return
    # once per run across its processes: a PID study and an envelope naming it tune the same servos
    results = once("servo_tuning", tuple(todo), lambda: run_side_by_side(
        [lambda m=m, ld=ld, sp=sp, o=o: (tune_paper_procedure(m, ld, sp), tune_optimizer(m, ld, sp, **o))
         for m, ld, sp, o in todo.values()]))
    _TUNING_CACHE.update(zip(todo, results))


def _spec_problem(study: PidStudy, design, j: str, model: ServoModel) -> StudyError | None:
    spec = study.spec[j]
    if model.parameters.latency_s >= spec.settle_by_s:
        return StudyError(study.path, "spec.duration_s", f"leaves no time to settle after the {j} servo's {model.parameters.latency_s} s latency")
    lim = design.joints[j]
    for post in spec.postures_rad:
        if not (lim.lower_rad <= post and post + spec.amplitude_rad <= lim.upper_rad):
            return StudyError(study.path, f"spec.postures_deg.{j}", f"a step from {math.degrees(post):g} deg leaves the joint range")
    return None


def run_pid_study(study: PidStudy, progress=None) -> PidResult:
    design = load_design(study.design)
    head = build_head_model(design)
    res = PidResult(study.title, design.name, design.principle)
    # The joints before the first with a bad spec are tuned (side by side); that one raises below, as it always has.
    servos, ready = {}, []
    for j in study.joints:
        servos[j] = (load_servo_model(study.servos[j]), compute_servo_load(head, j, source=f"design {design.name}"))
        if _spec_problem(study, design, j, servos[j][0]) is not None:
            break
        ready.append(j)
    if progress:
        for j in ready:
            progress(f"tuning {design.name}/{j}")
    _tune_side_by_side([(*servos[j], study.spec[j], study.optimizer) for j in ready])
    for j in study.joints:
        model, load = servos[j]
        spec = study.spec[j]
        problem = _spec_problem(study, design, j, model)
        if problem is not None:
            raise problem
        if progress and j not in ready:
            progress(f"tuning {design.name}/{j}")
        procedure, opt = _tune_cached(model, load, spec, study.optimizer)
        pg = None
        if j in study.printed_gains_firmware:
            kp, ki, kd = model.firmware.from_firmware(*study.printed_gains_firmware[j])
            pg = verify(model, load, Gains(kp, ki, kd), spec, "paper's printed gains")
        st = ServoTuning(j, model, load, procedure, opt, pg)
        st.robustness = check_robustness(model, load, st.selected.gains, spec)
        res.servos[j] = st
    return res


def load_pid(path) -> PidStudy:
    path = Path(path)
    return load_pid_study(path, read_toml(path, StudyError))


def tuned_gains(study: PidStudy) -> dict:
    """The gains a PID study selects, without its report extras (printed gains, robustness).

    Returns ``{joint: (Gains, StepSpec, servo model path)}``; the tuning is cached per process,
    so a run that also produces the study's report tunes once."""
    design = load_design(study.design)
    head = build_head_model(design)
    out = {}
    servos = {j: (load_servo_model(study.servos[j]), compute_servo_load(head, j, source=f"design {design.name}")) for j in study.joints}
    _tune_side_by_side([(*servos[j], study.spec[j], study.optimizer) for j in study.joints])
    for j in study.joints:
        model, load = servos[j]
        procedure, opt = _tune_cached(model, load, study.spec[j], study.optimizer)
        out[j] = (ServoTuning(j, model, load, procedure, opt).selected.gains, study.spec[j], Path(study.servos[j]).resolve())
    return out
