"""``headdesign urdf``: the design stage's command."""

from __future__ import annotations

import math

from ..errors import DesignError, InputError
from ._common import EXIT_FAILED, EXIT_OK, say


def cmd_urdf(args) -> int:
    from .._io import Outputs
    from ..design import check_urdf_dir, load_designs

    designs = load_designs(args.designs)  # all validated before anything is written
    if args.check:
        problems = check_urdf_dir(designs, args.output)
        for p in problems:
            print(p)
        if problems:
            return EXIT_FAILED
        say(f"{len(designs)} URDF(s) in {args.output} are up to date", args.quiet)
        return EXIT_OK
    outputs = Outputs()
    stage_urdfs(designs, args.output, outputs)
    fmts = [f for f in ("glb", "stl") if getattr(args, f)]
    if args.at and not fmts:
        raise InputError(None, "--at", "the joint state is for the 3-D models: give --glb or --stl too")
    for d in designs if fmts else ():
        stage_models(d, args.output, outputs, fmts, {j: math.radians(v) for j, v in (args.at or {}).items()})
    for p in outputs.commit():
        say(f"wrote {p}", args.quiet)
    return EXIT_OK


def stage_models(design, out_dir, outputs, fmts, q_rad: dict) -> None:
    """The assembled design at ``q_rad`` as 3-D models (``fmts``: "glb", "stl"), staged in ``outputs``."""
    from ..design.scene3d import assembled_scene, model_path, scene_bytes

    try:
        scene = assembled_scene(design, q_rad)
    except DesignError as e:
        if e.field.startswith("joints"):  # the joint state came from the flag
            raise InputError(None, "--at", f"{design.name}: {e.reason}") from None
        raise
    for f in fmts:
        outputs.add_bytes(model_path(design, out_dir, f), scene_bytes(scene, f))


def stage_urdfs(designs, out_dir, outputs) -> None:
    """Generate and check every URDF, staged in ``outputs`` (written when it is committed)."""
    from ..design.urdf import stage_urdf

    for d in designs:
        stage_urdf(d, out_dir, outputs)
