"""``headdesign init DIR``: a project folder holding a copy of the shipped ``studies/``.

The studies, design files, servo models and gains of the repository's ``studies/`` folder ship
inside the package as ``headdesign.project_studies`` (pyproject.toml maps that name onto
``studies/``: one copy in git). ``init`` copies them, byte for byte, into ``DIR/studies/``, ready
for ``headdesign run`` in ``DIR``. Every path inside a shipped file is relative to that file, so
the copy works wherever it is put.
"""

from __future__ import annotations

import os
import secrets
import shlex
import shutil
from pathlib import Path, PurePosixPath

from ..errors import InputError, OutputError
from ._common import EXIT_OK, say

SHIPPED = "headdesign.project_studies"
"""The package the wheel carries ``studies/`` as (``[tool.setuptools.package-dir]``)."""


def shipped_studies():
    """The shipped ``studies/`` folder, as an :mod:`importlib.resources` Traversable.

    From a wheel, the package data of :data:`SHIPPED`. From an editable install (``pip install
    -e .``) that name does not import: setuptools' editable finder cannot map a package without
    ``__init__.py`` onto a folder outside its parent (pypa/setuptools#4248, #4943). There the
    checkout headdesign is imported from is read instead: its pyproject.toml names the folder.
    """
    import importlib.resources

    try:
        return importlib.resources.files(SHIPPED)
    except ModuleNotFoundError:
        pass
    import tomllib

    import headdesign

    root = Path(headdesign.__file__).resolve().parents[1]
    try:
        folder = root / tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]["package-dir"][SHIPPED]
    except (OSError, KeyError, TypeError, tomllib.TOMLDecodeError):
        folder = None
    if folder is None or not folder.is_dir():
        raise InputError(Path(headdesign.__file__).parent, "", "this installation of headdesign ships no studies "
                                                               "(reinstall it: pip install headdesign)")
    return folder


def shipped_files(folder=None) -> dict[PurePosixPath, bytes]:
    """Every data file under ``folder`` (default: :func:`shipped_studies`), by its path inside it.

    What the wheel carries: no hidden files (setuptools' globs skip them) and no bytecode (pip
    compiles a shipped ``.py`` into ``__pycache__`` at install).
    """
    out: dict[PurePosixPath, bytes] = {}

    def walk(node, rel: PurePosixPath) -> None:
        for child in sorted(node.iterdir(), key=lambda c: c.name):
            if child.name.startswith(".") or child.name == "__pycache__" or child.name.endswith(".pyc"):
                continue
            if child.is_dir():
                walk(child, rel / child.name)
            else:
                out[rel / child.name] = child.read_bytes()

    walk(shipped_studies() if folder is None else folder, PurePosixPath())
    return out


def project_files(args) -> dict[PurePosixPath, bytes]:
    """What ``init`` writes, by its path inside ``DIR/studies``."""
    files = shipped_files()
    if not files:
        raise InputError(shipped_studies(), "", "no shipped studies in this installation of headdesign (reinstall it)")
    if getattr(args, "urdf", None):
        files.update(urdf_head_files(Path(args.urdf), args.name, files))
    return files


MAX_PACKAGE_BYTES = 500 * 2**20
"""A URDF package copied into a project: a head's meshes are megabytes; 500 MB is a whole robot's."""
SERVO = "ht_s_4315.toml"
"""The servo model the written design and studies start from (``studies/servos/``)."""


def _package_of(given: Path) -> tuple[Path, Path]:
    """``(package folder, URDF file)`` of ``--urdf``: a URDF file (its package is the folder
    above its ``urdf/`` folder, as ROS lays one out, or else its own folder) or a package folder
    holding exactly one ``.urdf``."""
    if not given.exists():
        raise InputError(given, "", "not found: give a URDF file or the folder of its package (--urdf)")
    if given.is_file():
        if given.suffix.lower() != ".urdf":
            raise InputError(given, "", "not a .urdf file: give a URDF file or the folder of its package (--urdf)")
        return (given.parent.parent if given.parent.name == "urdf" else given.parent), given
    found = sorted(p for p in given.rglob("*.urdf") if p.is_file())
    if len(found) != 1:
        listed = ", ".join(str(p.relative_to(given)) for p in found[:6]) or "none"
        raise InputError(given, "", f"holds {len(found)} URDF files ({listed}): name the one to use (--urdf PACKAGE/urdf/FILE.urdf)")
    return given, found[0]


def _package_place(package: Path, urdf: Path) -> PurePosixPath:
    """Where below ``designs/`` the package goes so that its ``package://NAME/...`` filenames
    resolve there as they do where it is now (the folders above the URDF are where the design
    looks): for a ROS package ``package://my_head/meshes/...`` that is ``my_head/``; for
    example-robot-data's ``package://example-robot-data/robots/romeo_description/...``,
    ``example-robot-data/robots/romeo_description/``. Without ``package://`` filenames, the
    package's own name."""
    import re

    text = urdf.read_text(encoding="utf-8", errors="replace")
    for name, rest in re.findall(r'package://([^/"\s]+)/([^"\s]+)', text):
        for root in [*urdf.parents]:
            if (root / name / rest).exists():
                try:
                    return PurePosixPath(*package.relative_to(root).parts)
                except ValueError:
                    break
        break
    return PurePosixPath(re.sub(r"[^A-Za-z0-9_.-]", "_", package.name) or "head")


def urdf_head_files(given: Path, name: str | None, shipped: dict) -> dict[PurePosixPath, bytes]:
    """The files ``init --urdf`` adds to ``studies/``: the package copied to ``designs/<package>/``,
    a design file with the role map guessed from the URDF's kinematics
    (:func:`headdesign.design.role_map.guess_roles`, printed for the user to check), a PID study
    and an envelope file for it, each starting from the shipped HT-S-4315 model."""
    import re

    from ..design.role_map import guess_roles

    package, urdf = _package_of(given.resolve())
    if PurePosixPath("servos", SERVO) not in shipped:
        raise InputError(shipped_studies(), "", f"the shipped studies have no servos/{SERVO}")
    files: dict[PurePosixPath, bytes] = {}
    total = 0
    where = _package_place(package, urdf)
    for p in sorted(package.rglob("*")):
        if p.is_file() and not any(part.startswith(".") or part == "__pycache__" for part in p.relative_to(package).parts):
            total += p.stat().st_size
            if total > MAX_PACKAGE_BYTES:
                raise InputError(package, "", f"is over {MAX_PACKAGE_BYTES >> 20} MB: copy the head's package alone")
            files[PurePosixPath("designs", *where.parts, *p.relative_to(package).parts)] = p.read_bytes()
    pkg = str(where)
    guess = guess_roles(urdf)
    name = name or re.sub(r"[^A-Za-z0-9_.-]", "_", guess.robot).strip("_.-") or "head"
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        raise InputError(None, "--name", f"must be letters, digits, '_', '-' or '.', starting with a letter or digit, got {name!r}")
    rel_urdf = PurePosixPath(pkg, *urdf.relative_to(package).parts)
    srdfs = sorted(package.rglob("*.srdf"))
    same = [p for p in srdfs if p.stem == urdf.stem]
    srdf = PurePosixPath(pkg, *(same or srdfs)[0].relative_to(package).parts) if (same or len(srdfs) == 1) else None
    for taken in (f"{name}.toml",):
        if PurePosixPath("designs", taken) in shipped:
            raise InputError(None, "--name", f"{name!r} is a shipped design's name: give another (--name)")
    roles = list(guess.joints)

    def table(d):
        return "{ " + ", ".join(f'{k} = "{v}"' for k, v in d.items()) + " }"

    why = "\n".join(f"#   {w}" for w in guess.why)
    design = (f"# Written by `headdesign init --urdf {given.name}`: {guess.robot}, the role map guessed from its kinematics at\n"
              f"# its neutral posture (check it; see headdesign/design/role_map.py for the rule):\n{why}\n"
              f"schema_version = 1\nname = \"{name}\"\n"
              f"description = \"{guess.robot} from the URDF package {pkg}, roles guessed by headdesign init\"\n\n"
              f"[model]\nurdf = \"{rel_urdf}\"\n"
              + (f"srdf = \"{srdf}\"                # the pairs it disables are not checked for collision\n" if srdf else "")
              + f"joints = {table(guess.joints)}\n"
              + (f"cameras = {table(guess.cameras)}\n" if guess.cameras else "# cameras = { left = \"<optical frame>\", right = \"...\" }   (none found: no gaze)\n")
              + f"servos = {table({r: f'../servos/{SERVO}' for r in roles})}\n")
    pid = (f"# Written by `headdesign init --urdf`: the servos of {name} tuned as studies/pid.toml tunes the BBCPD's.\n"
           f"schema_version = 1\nkind = \"pid\"\ntitle = \"PID tuning, {name}\"\nfigure = \"pid_{name}.png\"\n"
           f"design = \"designs/{name}.toml\"\n\n[spec]\namplitude_deg = 20.0\nband_deg = 0.022\nduration_s = 1.2\nhold_s = 0.3\n"
           "min_phase_margin_deg = 45.0\nmin_gain_margin_db = 6.0\n\n[optimizer]\nseed = 0\nmaxiter = 25\npopsize = 10\n")
    motions = [("tilt_saccade", {"tilt": 0.5})] + ([("pan_saccade", {r: 0.5 for r in roles if r != "tilt"})] if len(roles) > 1 else [])
    env = [f"# Written by `headdesign init --urdf`: {name} on HT-S-4315 servos against the BBCPD's envelope (studies/envelope.toml),",
           "# over saccades across half of each joint's range (from the URDF's limits, read when the file is written).",
           "schema_version = 1", 'kind = "envelope"', f'title = "Design envelope: {name} on HT-S-4315"', "",
           "[servos]", f'ht_s_4315 = "servos/{SERVO}"', "", f"[designs.{name}]", f'file = "designs/{name}.toml"',
           f"servos = {table({r: 'ht_s_4315' for r in roles})}", f'tuning = "pid_{name}.toml"', ""]
    limits = _limits_deg(urdf, guess.joints)
    for mname, share in motions:
        start = {r: round(limits[r][0] * f, 3) for r, f in share.items()}
        end = {r: round(limits[r][1] * f, 3) for r, f in share.items()}
        env += [f"[motions.{mname}]", 'kind = "saccade"', "speed_deg_s = 180.0", "accel_deg_s2 = 1000.0", "jerk_deg_s3 = 20000.0",
                "start_deg = { " + ", ".join(f"{r} = {v}" for r, v in start.items()) + " }",
                "end_deg = { " + ", ".join(f"{r} = {v}" for r, v in end.items()) + " }", ""]
    env += ["[tolerances]", "samples = 200", "seed = 0", "step_samples = 10", "mass_rel = { default = 0.05 }",
            "com_offset_m = { default = 0.002 }", "assembly_offset_m = { default = 0.001 }", "",
            "[requirements.peak_torque]", "margin = 0.8", "", "[requirements.rms_torque]", "margin = 0.8", "dwell_s = 1.0", "",
            "[requirements.torque_speed]", "margin = 0.1", "", "[requirements.peak_speed]", "margin = 1.0", "",
            "[requirements.settling_time]", "max_ms = 250.0", "", "[requirements.steady_state_error]", "max_deg = 0.022", "",
            "[requirements.no_self_collision]", "samples = 20", "", "[requirements.min_clearance]", "min_mm = 1.0", "samples = 20", ""]
    files[PurePosixPath("designs", f"{name}.toml")] = design.encode()
    files[PurePosixPath(f"pid_{name}.toml")] = pid.encode()
    files[PurePosixPath(f"envelope_{name}.toml")] = "\n".join(env).encode()
    return files


def _limits_deg(urdf: Path, joints: dict) -> dict:
    """Each mapped joint's limits in the URDF, deg (yourdfpy's reading)."""
    import math

    import yourdfpy

    u = yourdfpy.URDF.load(str(urdf), build_scene_graph=False, load_meshes=False, load_collision_meshes=False)
    out = {}
    for role, j in joints.items():
        lim = u.joint_map[j].limit
        if lim is None or lim.lower is None or lim.upper is None:
            raise InputError(urdf, f"joints.{j}.limit", "a mapped joint needs its lower and upper limits")
        out[role] = (math.degrees(lim.lower), math.degrees(lim.upper))
    return out


def cmd_init(args) -> int:
    from .._io import Outputs, check_writable, make_folders

    project = Path(args.dir)
    target = project / "studies"
    if project.exists() and not project.is_dir():
        raise OutputError(project, "", "is a file, not a folder: give a new or existing folder for the project")
    if os.path.lexists(target):
        raise OutputError(target, "", "already exists (init never overwrites one): give another folder, or remove it first")
    files = project_files(args)
    check_writable(*(target / rel for rel in files))  # an unwritable place is refused before anything is made

    created: list[Path] = []  # the folders made for DIR: removed again unless the copy completes
    staging = None
    done = False
    try:
        created += make_folders(project)
        staging = _fresh_folder(target)
        outputs = Outputs()
        for rel, data in files.items():
            outputs.add_bytes(staging / rel, data)
        try:
            outputs.commit()
        except OutputError as e:  # named as the user will look for it, not by the staging folder
            inside = Path(e.file).is_relative_to(staging)
            raise OutputError(target / Path(e.file).relative_to(staging) if inside else e.file, e.field, e.reason) from None
        if getattr(args, "urdf", None):
            _check_project(staging, target, project_name(files))
        os.rename(staging, target)  # the whole folder appears at once, or not at all
        done = True
    except OSError as e:
        raise OutputError(target, "", f"cannot write: {e.strerror or e}") from None
    finally:
        if not done:  # any failure, Ctrl-C included
            if staging is not None:
                shutil.rmtree(staging, ignore_errors=True)
            for d in reversed(created):
                try:
                    d.rmdir()
                except OSError:
                    pass

    say(f"wrote {target}{os.sep} ({_summary(files)})", args.quiet)
    name = project_name(files) if getattr(args, "urdf", None) else None
    if name:
        text = files[PurePosixPath("designs", f"{name}.toml")].decode()
        say(f"the role map of {target / 'designs' / (name + '.toml')}, guessed from the URDF (check it):", args.quiet)
        for line in text.splitlines():
            if line.startswith("#   ") or line.startswith(("joints =", "cameras =", "servos =")):
                say("  " + line.lstrip("# "), args.quiet)
    go = "headdesign run" if project.resolve() == Path.cwd().resolve() else f"cd {shlex.quote(str(project))} && headdesign run"
    say(f"next: {go}", args.quiet)
    return EXIT_OK


def project_name(files) -> str | None:
    """The design ``--urdf`` wrote (the one design file not shipped with a [model] table)."""
    for rel, data in files.items():
        if rel.parent == PurePosixPath("designs") and rel.suffix == ".toml" and data.startswith(b"# Written by `headdesign init --urdf"):
            return rel.stem
    return None


def _check_project(staging: Path, target: Path, name: str) -> None:
    """The written design, PID study and envelope file load as the commands will load them
    (every input validated), or nothing is written: errors name the files where they will be."""
    from ..checks import load_study
    from ..design import load_design

    try:
        load_design(staging / "designs" / f"{name}.toml")
        load_study(staging / f"pid_{name}.toml")
        load_study(staging / f"envelope_{name}.toml")
    except InputError as e:
        staged, final = staging.resolve(), target.resolve()
        f = Path(e.file).resolve() if e.file and e.file != "<memory>" else None
        where = final / f.relative_to(staged) if f is not None and f.is_relative_to(staged) else e.file
        reason = e.reason.replace(str(staged), str(final))
        raise type(e)(where, e.field, f"the written design does not load ({reason}): fix the URDF or write the map by hand") from None


def _fresh_folder(target: Path) -> Path:
    """A new, empty, hidden folder beside ``target`` (mode 0777 less the umask, as ``mkdir`` makes
    one: ``tempfile.mkdtemp`` would leave the project's ``studies/`` private)."""
    for _ in range(100):
        d = target.parent / f".{target.name}.{secrets.token_hex(6)}.tmp"
        try:
            d.mkdir()
            return d
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {target}")


def _summary(files) -> str:
    """``23 files: 12 study files, designs/ 10, gains/ 1, servos/ 3``."""
    top = [rel for rel in files if len(rel.parts) == 1]
    studies = sum(1 for rel in top if rel.suffix == ".toml")
    folders: dict[str, int] = {}
    for rel in files:
        if len(rel.parts) > 1:
            folders[rel.parts[0]] = folders.get(rel.parts[0], 0) + 1
    parts = [f"{studies} study files"] + ([f"{len(top) - studies} other"] if len(top) > studies else [])
    parts += [f"{name}/ {n}" for name, n in sorted(folders.items())]
    return f"{len(files)} files: " + ", ".join(parts)
