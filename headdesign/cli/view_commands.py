"""``headdesign view``: a design in the web viewer, until Ctrl-C."""

from __future__ import annotations

import time

from ._common import camera_intrinsics, say, study_of_kind


def cmd_view(args) -> int:
    from ..design import load_design
    from ..dynamics import build_head_model
    from ..viewer import HeadViewer, default_motions, study_motion

    design = load_design(args.design)  # everything validated before the server starts
    head = build_head_model(design)
    motions, skipped = default_motions(head)
    for path in args.study or ():
        motions.append(study_motion(study_of_kind(path, ("torque",), "view --study"), head))
    intrinsics = camera_intrinsics(args.camera)
    viewer = HeadViewer(design, motions, port=args.port, intrinsics=intrinsics, notes=[f"not offered: {s}" for s in skipped])
    try:
        say(f"headdesign view: {design.name} at {viewer.url} (Ctrl-C stops)", args.quiet)
        while True:
            time.sleep(3600)
    finally:
        viewer.close()
