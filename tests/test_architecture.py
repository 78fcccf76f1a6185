"""The layers of docs/architecture.md, checked on every module's imports (read from the source,
nothing imported):

* dem imports neither the FEniCSx stack nor continuum or coupling;
* continuum never imports dem or coupling, and only its compat layer (continuum._fem) imports
  dolfinx or petsc4py;
* coupling, demos and benchmarks never import dolfinx, petsc4py or continuum._fem (they use the
  continuum's public API);
* dem's modules import each other at the top only, and without a cycle (no import inside a
  function to break one);
* the step kernels and the laws take their JIT flags from dem.jit, nowhere else.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FEM_STACK = ("dolfinx", "petsc4py", "ufl", "basix", "ffcx")


def modules(package: str):
    for path in sorted((ROOT / package).rglob("*.py")):
        yield path


def imports(path: Path):
    """(name, at module level) of every import in the file, relative ones resolved."""
    tree = ast.parse(path.read_text(), filename=str(path))
    pkg = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    if path.name == "__init__.py":
        pkg = pkg.rsplit(".", 1)[0] + ".__init__"
    top = {id(n) for n in tree.body}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, id(node) in top
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[:-node.level]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            yield name, id(node) in top
            for a in node.names:                      # from . import io: the submodule dem.io
                yield f"{name}.{a.name}", id(node) in top


def _roots(name):
    return name.split(".")[0]


@pytest.mark.parametrize("package, forbidden", [
    ("dem", FEM_STACK + ("continuum", "coupling", "mpi4py")),
    ("continuum", ("dem", "coupling")),
    ("coupling", ("dolfinx", "petsc4py", "ufl")),
    ("demos", ("dolfinx", "petsc4py", "ufl")),
    ("benchmarks", ("dolfinx", "petsc4py", "ufl")),
])
def test_layers(package, forbidden):
    bad = [(p.relative_to(ROOT).as_posix(), n) for p in modules(package) for n, _ in imports(p)
           if _roots(n) in forbidden]
    assert not bad, bad


def test_only_the_compat_layer_calls_dolfinx():
    bad = [(p.relative_to(ROOT).as_posix(), n) for p in modules("continuum") for n, _ in imports(p)
           if _roots(n) in ("dolfinx", "petsc4py", "basix", "ffcx") and "_fem" not in p.parts]
    assert not bad, bad
    private = [(p.relative_to(ROOT).as_posix(), n) for pkg in ("coupling", "demos", "benchmarks")
               for p in modules(pkg) for n, _ in imports(p) if n.startswith("continuum._fem")]
    assert not private, private


def test_dem_imports_at_the_top_and_without_cycles():
    graph = {}
    late = []
    for p in modules("dem"):
        me = ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        deps = set()
        for n, at_top in imports(p):
            if _roots(n) != "dem":
                continue
            if not at_top:
                late.append((me, n))
            deps.add(n.removesuffix(".__init__"))
        graph[me] = deps
    assert not late, late
    known = set(graph)
    edges = {m: {d for d in deps if d in known and d != m} for m, deps in graph.items()}
    # a package imports its submodules' names; a submodule's parent package is imported first,
    # by Python, and is no edge of the module's own
    state = {}

    def visit(m, path):
        state[m] = 1
        for d in sorted(edges[m]):
            if d.startswith(m + "."):          # a package importing its own submodules
                continue
            if m.startswith(d + "."):          # a submodule importing its package's names
                continue
            if state.get(d) == 1:
                raise AssertionError("import cycle: " + " -> ".join(path + [d]))
            if d not in state:
                visit(d, path + [d])
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])


def test_one_jit_configuration():
    """No module outside dem/jit.py defines fastmath flags or JIT option sets of its own (the
    staged loop's noalias variant derives from dem.jit's)."""
    bad = []
    for pkg in ("dem", "coupling"):
        for p in modules(pkg):
            if p.name == "jit.py":
                continue
            text = p.read_text()
            if '"nnan"' in text or "cache=True" in text:
                bad.append(p.relative_to(ROOT).as_posix())
    assert not bad, bad
