"""The package's shape: no import cycles between modules, and data flowing one way down the stages.

Every import statement counts, at module level or inside a function (an import inside a
function hides a cycle from the interpreter, not from a reader). Importing ``a.b.c`` also runs
the ``__init__`` of every package on the way that the importer is not already inside, so those
count as edges too.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "headdesign"

STAGES = {
    # foundation: used by every stage, imports none
    "headdesign": 0, "headdesign.errors": 0, "headdesign._io": 0, "headdesign._toml": 0, "headdesign._csv": 0, "headdesign.parallel": 0,
    "headdesign._signals": 0, "headdesign._markdown": 0, "headdesign._plots": 0, "headdesign._shared": 0,
    "headdesign._console": 10, "headdesign.__main__": 11,
    "headdesign.design": 1,
    "headdesign.optimal_gaze": 1,
    "headdesign.dynamics": 2,
    "headdesign.collision": 3,
    "headdesign.servo": 4,
    "headdesign.gaze": 5,
    "headdesign.checks": 6,
    "headdesign.drawing": 7,
    "headdesign.viewer": 7,
    "headdesign.report": 8,
    "headdesign.cli": 9,
}
"""Rank of each stage: a module may import its own stage and lower ranks only."""


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def is_package(name: str, mods: dict[str, Path]) -> bool:
    return mods[name].name == "__init__.py"


def imports_of(name: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """The headdesign modules that importing ``name`` (and calling its functions) imports."""
    base = name if is_package(name, mods) else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                mod = ".".join(anchor + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # `from pkg import sub` imports the submodule; `from mod import name` the module
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in mods else mod for a in node.names]
        for t in targets:
            if not (t == "headdesign" or t.startswith("headdesign.")):
                continue
            while t not in mods:  # `import headdesign.x.y` of a name inside a module
                t = t.rpartition(".")[0]
            out.add(t)
            # The packages on the way that the importer is not already inside run their __init__.
            parts = t.split(".")
            for k in range(1, len(parts)):
                pkg = ".".join(parts[:k])
                if not (name == pkg or name.startswith(pkg + ".")):
                    out.add(pkg)
    out.discard(name)
    return out


@functools.cache
def import_graph() -> dict[str, set[str]]:
    mods = modules()
    return {n: imports_of(n, p, mods) for n, p in mods.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph as a path [a, b, ..., a], or None (iterative DFS)."""
    state: dict[str, int] = {}
    for start in sorted(graph):
        if state.get(start):
            continue
        stack = [(start, iter(sorted(graph[start])))]
        path = [start]
        state[start] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                stack.append((nxt, iter(sorted(graph.get(nxt, ())))))
                path.append(nxt)
    return None


def stage_of(name: str) -> str:
    best = max((s for s in STAGES if name == s or name.startswith(s + ".")), key=len)
    return best


def test_cycle_finder_finds_a_planted_cycle():
    # The checker itself: a cycle through a function-level import is one.
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_import_reader_counts_imports_inside_functions(tmp_path):
    mods = {"headdesign": Path("x/__init__.py"), "headdesign.p": Path("p/__init__.py"), "headdesign.p.a": tmp_path / "a.py",
            "headdesign.q": Path("q/__init__.py"), "headdesign.q.b": Path("b.py")}
    (tmp_path / "a.py").write_text("def f():\n    from ..q.b import g\n    return g\n", encoding="utf-8")
    # the module, and the package whose __init__ runs on the way (headdesign is already running)
    assert imports_of("headdesign.p.a", tmp_path / "a.py", mods) == {"headdesign.q.b", "headdesign.q"}


def test_no_import_cycles():
    graph = import_graph()
    assert len(graph) > 40
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("module", sorted(modules()))
def test_stages_import_only_downwards(module):
    for target in sorted(import_graph()[module]):
        src, dst = stage_of(module), stage_of(target)
        if src != dst:
            # the foundation's modules may use each other (the cycle test still holds them)
            assert STAGES[dst] < STAGES[src] or STAGES[dst] == STAGES[src] == 0, f"{module} (stage {src}) imports {target} (stage {dst}): a lower stage imports a higher one"


@pytest.mark.parametrize("package", sorted(n for n, p in modules().items() if p.name == "__init__.py"))
def test_every_stage_says_what_it_takes_and_gives(package):
    doc = ast.get_docstring(ast.parse(modules()[package].read_text(encoding="utf-8")))
    assert doc, f"{package}/__init__.py has no docstring"
    if package.count(".") == 1 and package not in ("headdesign.cli",):
        assert "Takes in" in doc and "Gives out" in doc, f"{package}: say what the stage takes in and gives out"


def test_readme_module_table_names_every_module():
    """The README's architecture section says where every module is (its table is the map a
    newcomer reads)."""
    readme = (PACKAGE.parent / "README.md").read_text(encoding="utf-8")
    section = readme[readme.index("## Architecture"):readme.index("## Tests and CI")]
    stage_inits = section[section.index("`headdesign/<stage>/__init__.py`"):].splitlines()[0]
    missing = []
    for name, path in modules().items():
        rel = path.relative_to(PACKAGE.parent).as_posix()
        if f"`{rel}`" in section or f"`{rel.rsplit('/', 1)[0]}/`" in section:
            continue
        if path.name == "__init__.py" and f"`{name.rsplit('.', 1)[-1]}`" in stage_inits:
            continue
        missing.append(rel)
    assert not missing, f"README's architecture section does not name {missing}"
