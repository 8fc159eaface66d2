"""Regenerate the BBCPD's CAD parts (STEP and STL, in mm) from the catalogue's dimensions.

    pip install build123d && python studies/designs/parts/make_parts.py

The parts, each in its catalogue frame (origin at the centre of its bounding box, x forward, y
left, z up), sized from ``../catalogue.toml`` (the paper gives no drawings, Sec. 3):

- ``transmission_frame``: the open frame, a 30 x 240 x 380 mm block less its 220 x 360 mm
  opening (10 mm bars): the very solid the box model composes from four bars.
- ``servo``: the HT-S-4315's 40 x 20 x 36.5 mm body with its output shaft (8 mm across, 4 mm
  long) on the centre of its top face: 40.5 mm over the shaft, the catalogue's height.
- ``camera``: a 30 x 40 x 40 mm housing with a 16 mm M12 lens 15 mm long along +x: 45 mm deep
  over the lens, the catalogue's depth.

STEP files carry the exact solids (OCP reads their mass properties from the B-rep); STL files
are their tessellation, 0.01 mm chordal tolerance, which `bbcpd_cad.toml` uses so that the
main job needs no CAD kernel. Both are committed; `tests/test_cad_parts.py` checks them against
this script's dimensions.
"""

from __future__ import annotations

import datetime
from pathlib import Path

import build123d as bd

HERE = Path(__file__).resolve().parent
STAMP = datetime.datetime(2026, 1, 1)  # a fixed STEP timestamp: the same file every run

# Dimensions in mm (build123d's unit); see the module docstring for where they come from.
FRAME = dict(depth=30.0, width=240.0, height=380.0, bar=10.0)
SERVO = dict(x=40.0, y=20.0, body_z=36.5, shaft_d=8.0, shaft_h=4.0)
CAMERA = dict(housing_x=30.0, y=40.0, z=40.0, lens_d=16.0, lens_l=15.0)


def transmission_frame() -> bd.Part:
    f = FRAME
    outer = bd.Box(f["depth"], f["width"], f["height"])
    opening = bd.Box(f["depth"] + 2, f["width"] - 2 * f["bar"], f["height"] - 2 * f["bar"])
    return outer - opening


def servo() -> bd.Part:
    s = SERVO
    total = s["body_z"] + s["shaft_h"]
    body = bd.Pos(0, 0, -total / 2 + s["body_z"] / 2) * bd.Box(s["x"], s["y"], s["body_z"])
    shaft = bd.Pos(0, 0, total / 2 - s["shaft_h"] / 2) * bd.Cylinder(s["shaft_d"] / 2, s["shaft_h"])
    return body + shaft


def camera() -> bd.Part:
    c = CAMERA
    total = c["housing_x"] + c["lens_l"]
    housing = bd.Pos(-total / 2 + c["housing_x"] / 2, 0, 0) * bd.Box(c["housing_x"], c["y"], c["z"])
    lens = bd.Pos(total / 2 - c["lens_l"] / 2, 0, 0) * bd.Rot(0, 90, 0) * bd.Cylinder(c["lens_d"] / 2, c["lens_l"])
    return housing + lens


PARTS = {"transmission_frame": transmission_frame, "servo": servo, "camera": camera}


def main() -> None:
    for name, make in PARTS.items():
        part = make()
        bd.export_step(part, HERE / f"{name}.step", unit=bd.Unit.MM, timestamp=STAMP)
        bd.export_stl(part, HERE / f"{name}.stl", tolerance=0.01, angular_tolerance=0.1)
        bb = part.bounding_box()
        print(f"{name}: volume {part.volume:.3f} mm^3, box {bb.size.X:.3f} x {bb.size.Y:.3f} x {bb.size.Z:.3f} mm")


if __name__ == "__main__":
    main()
