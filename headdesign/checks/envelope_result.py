"""The outcome of an envelope check: one :class:`RequirementResult` per requirement, design and
servo, and its table (terminal), JSON and JUnit XML (any CI)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field


@dataclass
class RequirementResult:
    """One requirement of one design (one servo for per-joint requirements).

    Attributes:
        nominal, worst, limit: The value of the nominal design, the worst value over the
            Monte Carlo samples, and the limit, all in ``si_unit`` (SI; ``scale`` converts
            them to the display ``unit``).
        pass_fraction: Fraction of the samples (nominal included) that meet the limit.
        samples, worst_sample: How many were evaluated; the index of the worst (0: nominal).
        status: ``pass``, ``fail`` or ``skipped`` (not evaluated; ``reason`` says why).
    """

    design: str
    requirement: str
    joint: str | None
    description: str
    unit: str
    scale: float
    si_unit: str
    nominal: float
    worst: float
    limit: float
    pass_fraction: float
    samples: int
    worst_sample: int | None
    status: str
    reason: str = ""
    at_least: bool = False
    """The value is held above the limit (a clearance): the worst is the smallest."""

    @property
    def id(self) -> str:
        return f"{self.requirement}[{self.joint}]" if self.joint else self.requirement

    @property
    def margin(self) -> float:
        """1 - worst / limit, or worst / limit - 1 for a value held above its limit (negative: by
        how much it fails); NaN for a limit that is no scale (no_self_collision's contact)."""
        if self.status == "skipped" or not self.limit:
            return math.nan
        if self.at_least:
            return self.worst / self.limit - 1.0 if self.limit > 1e-6 else math.nan
        return 1.0 - self.worst / self.limit

    def to_dict(self) -> dict:
        return {"id": self.id, "requirement": self.requirement, "joint": self.joint, "description": self.description,
                "status": self.status, "reason": self.reason, "nominal": self.nominal, "worst": self.worst, "limit": self.limit,
                "margin": self.margin, "pass_fraction": self.pass_fraction, "samples": self.samples,
                "worst_sample": self.worst_sample, "display_unit": self.unit, "display_scale": self.scale,
                "sense": "at_least" if self.at_least else "at_most"}


@dataclass
class EnvelopeResult:
    """Every requirement of every design of an envelope file: the table, JSON and JUnit."""

    title: str
    path: str
    samples: int
    seed: int
    motions: dict
    results: list = field(default_factory=list)
    worst_postures: dict = field(default_factory=dict)
    motion_tables: dict = field(default_factory=dict)
    """Per design: each motion's peak torque per joint and mechanical energy (nominal design)."""
    gaze_budgets: dict = field(default_factory=dict)
    """Per design: the gaze-error budget's samples and ablation (``gaze_error``)."""
    clearances: dict = field(default_factory=dict)
    """Per design: the nominal clearance of each motion (its pair and time) and each joint's
    usable range before first contact (:mod:`headdesign.checks.clearance`)."""
    worst_models: dict = field(default_factory=dict, repr=False)
    """Per design, when asked for (``run_envelope(models=True)``): (trimesh Scene, caption,
    distance m) of its smallest clearance (:func:`~headdesign.checks.clearance.worst_clearance_model`)."""
    gains_from: dict = field(default_factory=dict)
    """Per design: the file its gains come from (a tuning or firmware JSON shipped, or a PID
    study tuned in the run), relative to the envelope file."""

    @property
    def passed(self) -> bool:
        return all(r.status != "fail" for r in self.results)

    def design_names(self) -> list[str]:
        return list(dict.fromkeys(r.design for r in self.results))

    def failures(self) -> list[RequirementResult]:
        return [r for r in self.results if r.status == "fail"]

    def to_dict(self) -> dict:
        return {
            "schema_version": 1,
            "units": "SI (N·m, rad, rad/s, W, J, kg, s); display_scale converts to display_unit",
            "title": self.title, "file": self.path, "monte_carlo": {"samples": self.samples, "seed": self.seed},
            "motions": self.motions, "passed": self.passed,
            "designs": {d: {"passed": all(r.status != "fail" for r in self.results if r.design == d),
                            "worst_holding_posture_deg": self.worst_postures.get(d), "gains_from": self.gains_from.get(d),
                            "gaze_budget": self.gaze_budgets.get(d), "motions": self.motion_tables.get(d),
                            "clearance": self.clearances.get(d),
                            "requirements": [r.to_dict() for r in self.results if r.design == d]} for d in self.design_names()},
        }

    def table(self) -> str:
        lines = [f"{self.title}: {self.samples} Monte Carlo samples (seed {self.seed}) and the nominal design"]
        for d in self.design_names():
            rows = [r for r in self.results if r.design == d]
            ok = all(r.status != "fail" for r in rows)
            lines.append(f"design {d}: {'PASS' if ok else 'FAIL'}")
            lines.append(f"  {'requirement':<28} {'worst':>13} {'limit':>13} {'margin':>8} {'pass':>7}  result")
            for r in rows:
                if r.status == "skipped":
                    lines.append(f"  {r.id:<28} {'—':>13} {_fmt(r.limit * r.scale, r.unit):>13} {'':>8} {'':>7}  skipped ({r.reason})")
                    continue
                lines.append(f"  {r.id:<28} {_fmt(r.worst * r.scale, r.unit):>13} {_fmt(r.limit * r.scale, r.unit):>13} "
                             f"{r.margin:>7.1%} {r.pass_fraction:>7.1%}  {r.status}")
        return "\n".join(lines)

    def junit(self) -> str:
        """JUnit XML: a test suite per design, a test case per requirement."""
        root = ET.Element("testsuites", name=f"headdesign envelope {self.path}", tests=str(len(self.results)),
                          failures=str(len(self.failures())), skipped=str(sum(r.status == "skipped" for r in self.results)))
        for d in self.design_names():
            rows = [r for r in self.results if r.design == d]
            suite = ET.SubElement(root, "testsuite", name=f"envelope.{d}", tests=str(len(rows)),
                                  failures=str(sum(r.status == "fail" for r in rows)), skipped=str(sum(r.status == "skipped" for r in rows)))
            for r in rows:
                case = ET.SubElement(suite, "testcase", classname=f"envelope.{d}", name=r.id, time="0")
                text = (f"{r.description}: worst {_fmt(r.worst * r.scale, r.unit)} (nominal {_fmt(r.nominal * r.scale, r.unit)}) "
                        f"against limit {_fmt(r.limit * r.scale, r.unit)}; {r.pass_fraction:.1%} of {r.samples} samples pass")
                if r.status == "fail":
                    ET.SubElement(case, "failure", message=text, type="RequirementNotMet").text = text
                elif r.status == "skipped":
                    ET.SubElement(case, "skipped", message=r.reason)
                else:
                    ET.SubElement(case, "system-out").text = text
        ET.indent(root)
        return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _fmt(x: float, unit: str) -> str:
    if x is None or not math.isfinite(x):
        return f"{x} {unit}".strip()
    return f"{x:.4g} {unit}".strip()
