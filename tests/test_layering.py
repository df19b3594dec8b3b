"""Layering: data flows one way, outputs/budget/trust -> kernels/mesh -> bonded/terms ->
constraints/linalg -> calculator/convergence -> relaxation -> analysis -> scenes ->
studies -> cli.  Every import of a package module, at the top of a file or inside a
function, goes to the same layer or a lower one, and no two modules import each other
(a function-local import that hides a cycle is a cycle, and so is an import for type
hints only, under ``if TYPE_CHECKING``: it never runs, but the two modules know each
other all the same).  Only the package face
(``ase_sheet/__init__``, ASE's plugin hooks) may import anything, lazily; every other
module must be placed in a layer, by its most specific dotted name."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).parents[1] / "ase_sheet"

LAYERS = [
    {"outputs", "budget", "trust", "compat", "faults", "pardiso"},
    {"kernels", "mesh", "material", "factorization"},
    {"bonded", "terms"},
    {"constraints", "supports", "linalg", "io"},
    {"calculator", "convergence"},
    # siblings: measuring a state never depends on the solver, nor solving on measuring
    ({"newton", "relaxation", "recipes_cg", "modes"}, {"analysis"}),
    {"scenes"},
    # a scene's own studies (the crescent's paper study: studies/paper) are of this layer
    {"studies"},
    {"cli"},
]
FACE = {"ase_sheet.__init__", "ase_sheet._register", "ase_sheet.plugin"}


def place(module: str) -> tuple[int, int] | None:
    """(layer, sibling group) of ``module``: its most specific name in LAYERS
    (``studies.paper`` before ``studies``); a layer of one group is group 0."""
    parts = module.split(".")[1:] or ["__init__"]
    for n in range(len(parts), 0, -1):
        name = ".".join(parts[:n])
        for i, entry in enumerate(LAYERS):
            groups = entry if isinstance(entry, tuple) else (entry,)
            for g, names in enumerate(groups):
                if name in names:
                    return i, g
    return None


def layer(module: str) -> int | None:
    where = place(module)
    return None if where is None else where[0]


def imports(module: str, source: str) -> list[tuple[str, int]]:
    """(imported ase_sheet module, line) for every import in ``source``."""
    package = module if module.endswith("__init__") else module.rsplit(".", 1)[0]
    package = package.removesuffix(".__init__")
    out = []
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("ase_sheet"):
                # "from . import x" imports the submodule x when it is one
                names = [a.name for a in node.names]
                subs = [f"{target}.{n}" for n in names if _is_module(f"{target}.{n}")]
                out += [(t, node.lineno) for t in (subs or [target])]
        elif isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names if a.name.startswith("ase_sheet")]
    return out


def _is_module(name: str) -> bool:
    rel = Path(*name.split(".")[1:])
    return (PACKAGE / rel).with_suffix(".py").exists() or (PACKAGE / rel).is_dir()


def violations(modules: dict[str, str]) -> list[str]:
    """Upward imports and import cycles among ``modules`` (name -> source)."""
    bad, graph = [], {}
    for name, source in modules.items():
        edges = imports(name, source)
        graph[name] = {t for t, _ in edges}
        if name in FACE:
            continue
        here = place(name)
        if here is None:
            bad.append(f"{name} is in no layer: place it in LAYERS")
        for target, line in edges:
            there = place(target)
            if here is None or there is None:
                continue
            if there[0] > here[0]:
                bad.append(f"{name}:{line} imports {target} (layer {there[0]} > {here[0]})")
            elif there[0] == here[0] and there[1] != here[1]:
                bad.append(f"{name}:{line} imports its sibling {target} (layer {here[0]})")
    # cycles among modules (packages count as their __init__)
    def norm(t):
        return t if t in graph else (t + ".__init__" if t + ".__init__" in graph else t)

    seen, stack = set(), []

    def visit(n):
        if n in stack:
            cyc = stack[stack.index(n):] + [n]
            if not any(m in FACE for m in cyc):
                bad.append("cycle: " + " -> ".join(cyc))
            return
        if n in seen:
            return
        seen.add(n)
        stack.append(n)
        for t in sorted(graph.get(n, ())):
            visit(norm(t))
        stack.pop()

    for n in sorted(graph):
        visit(n)
    return bad


def package_modules() -> dict[str, str]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        out[".".join(rel.parts)] = path.read_text()
    return out


def test_the_package_is_layered_without_cycles():
    assert violations(package_modules()) == []


def test_the_check_sees_a_module_it_does_not_place():
    mods = package_modules()
    mods["ase_sheet.scratch"] = "from .calculator import SheetCalculator\n"
    assert "ase_sheet.scratch is in no layer: place it in LAYERS" in violations(mods)


def test_the_check_sees_an_upward_import_and_a_hidden_cycle():
    """Negative controls: a calculator that imports the analysis inside a function, and
    two analysis modules that import each other (fields imports curvature)."""
    mods = package_modules()
    mods["ase_sheet.calculator"] += "\n\ndef f():\n    from .analysis.state import load_state\n"
    mods["ase_sheet.analysis.curvature"] += "\n\ndef g():\n    from .fields import node_areas\n"
    found = violations(mods)
    assert any("ase_sheet.calculator" in v and "analysis.state" in v for v in found)
    assert any(v.startswith("cycle:") and "analysis.curvature" in v for v in found)


def test_the_check_sees_measuring_depend_on_the_solver():
    """Control: the analysis importing relaxation (as analysis.state once did for
    convergence_of) is a sibling import, refused."""
    mods = package_modules()
    mods["ase_sheet.analysis.state"] += "\n\ndef g():\n    from ..relaxation import relax\n"
    assert any("analysis.state" in v and "sibling ase_sheet.relaxation" in v
               for v in violations(mods))


def test_the_check_sees_a_cycle_of_type_hints():
    """Control: an import under ``if TYPE_CHECKING`` back to a module that imports this
    one (as the crescent's levels once did of its scene) is a cycle."""
    mods = package_modules()
    mods["ase_sheet.scenes.crescent.levels"] += (
        "\n\nfrom typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
        "    from .scene import CrescentScene\n")
    assert any(v.startswith("cycle:") and "crescent.levels" in v and "crescent.scene" in v
               for v in violations(mods))

