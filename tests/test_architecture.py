"""The package's arrows, checked from the source (docs/design.md section 8).

Every module under ``hybridsim/`` is parsed with :mod:`ast`; every import
statement counts, at module level or inside a function, absolute or relative.
The rules:

- a kernel module (``hybridsim/kernels/*``) imports only kernel modules, plus
  ``numpy``, ``numba`` and ``math``;
- the layers are ordered, bottom first::

      kernels <- model <- effects <- simulation <- fitting <- peers <- diagnosis <- synthetic <- app

  and a module imports only from its own layer or a lower one.  ``errors``,
  ``progress``, ``kernel_cache`` and ``plots`` are shared leaves: ``errors``,
  ``progress`` and ``kernel_cache`` import nothing of the package and anything
  but the kernels may import them;
  ``plots`` imports ``errors`` and, inside functions only, ``model``; anything
  above ``model`` may import it;
- nothing imports ``hybridsim.app`` except ``hybridsim/__main__.py``; the
  package facade ``hybridsim/__init__.py`` is imported from ``app`` only;
- no import cycle, between subpackages or between modules (a cycle through
  function-level imports is still a cycle: the two modules cannot be
  understood, or moved, one without the other);
- a private name (``_x``) is not imported from another module, and a private
  module (``pkg/_x.py``) is imported only from inside its own package;
- every ``hybridsim.*`` import names a module or a name that exists.

A failure lists each offending import as ``path:line: statement -- rule``.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "hybridsim"

#: bottom first; a module may import its own layer and the layers before it
LAYERS = ("kernels", "model", "effects", "simulation", "fitting", "peers", "diagnosis", "synthetic", "app")
#: shared leaves: they import nothing of the package, and anything but the kernels may import them
LEAVES = ("errors", "progress", "kernel_cache")
#: what a kernel module may import from outside the package
KERNEL_THIRD_PARTY = {"numpy", "numba", "math", "__future__"}


@dataclass(frozen=True)
class Import:
    """One imported target, resolved to a ``hybridsim.*`` module where it is one."""

    source: str        # importing module, e.g. "hybridsim.kernels.lock"
    path: Path         # its file
    line: int
    statement: str     # the source text of the import
    target: str        # the module imported (or whose name is imported)
    name: str | None   # the name taken from ``target`` (``from target import name``), else None
    in_function: bool

    def where(self):
        return f"{self.path.relative_to(ROOT)}:{self.line}: {self.statement}"


def module_name(path):
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}


def is_package(name):
    return MODULES.get(name, Path()).name == "__init__.py"


def _function_lines(tree):
    """Line ranges of every function body, to tell function-level imports from module-level ones."""
    return [(node.lineno, node.end_lineno) for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))]


def imports_of(name):
    path = MODULES[name]
    text = path.read_text(encoding="utf-8")
    tree = ast.parse(text, filename=str(path))
    functions = _function_lines(tree)
    package = name if is_package(name) else name.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        statement = " ".join(ast.get_source_segment(text, node).split())
        if len(statement) > 110:
            statement = statement[:100] + " ..."
        inside = any(start < node.lineno <= end for start, end in functions)
        common = dict(source=name, path=path, line=node.lineno, statement=statement, in_function=inside)
        if isinstance(node, ast.Import):
            for alias in node.names:
                found.append(Import(target=alias.name, name=None, **common))
            continue
        if node.level:
            base = package.split(".")
            if node.level > 1:
                base = base[: len(base) - (node.level - 1)]
            module = ".".join(base + ([node.module] if node.module else []))
        else:
            module = node.module
        for alias in node.names:
            submodule = f"{module}.{alias.name}"
            if submodule in MODULES:
                found.append(Import(target=submodule, name=None, **common))
            else:
                found.append(Import(target=module, name=alias.name, **common))
    return found


ALL_IMPORTS = [imp for name in MODULES for imp in imports_of(name)]
INTERNAL = [imp for imp in ALL_IMPORTS if imp.target == "hybridsim" or imp.target.startswith("hybridsim.")]


def room(module):
    """The part of the package a module belongs to: a layer, 'errors', 'plots', 'facade' or 'main'."""
    parts = module.split(".")
    if len(parts) == 1:
        return "facade"
    return {"__main__": "main"}.get(parts[1], parts[1])


def report(violations):
    return "\n" + "\n".join(sorted(set(violations)))


def test_the_package_is_where_the_test_looks():
    # a rename that moved the sources would otherwise leave every rule vacuously true
    assert {"hybridsim.kernels.lock", "hybridsim.simulation.methods", "hybridsim.app.cli"} <= set(MODULES)
    assert len(INTERNAL) > 100


def test_kernels_import_only_kernels_numpy_numba_math():
    violations = []
    for imp in ALL_IMPORTS:
        if room(imp.source) != "kernels":
            continue
        top = imp.target.split(".")[0]
        if top == "hybridsim":
            if room(imp.target) != "kernels":
                violations.append(f"{imp.where()} -- a kernel imports a non-kernel module ({imp.target})")
        elif top not in KERNEL_THIRD_PARTY:
            violations.append(f"{imp.where()} -- a kernel imports {top} (allowed: numpy, numba, math)")
    assert not violations, report(violations)


def test_nothing_imports_the_app():
    violations = []
    for imp in INTERNAL:
        source, target = room(imp.source), room(imp.target)
        if target == "app" and source not in ("app", "main"):
            violations.append(f"{imp.where()} -- only hybridsim/__main__.py imports hybridsim.app")
        if target == "facade" and source not in ("app", "main"):
            violations.append(f"{imp.where()} -- a name from the package facade hybridsim/__init__.py "
                              f"(import it from its own module)")
    assert not violations, report(violations)


def allowed(source, target):
    """May a module in room ``source`` import from room ``target``?  (None: yes; else the rule broken.)"""
    if source == target:
        return None
    if source in LEAVES:
        return f"{source}.py is a leaf: it imports nothing of the package"
    if target in LEAVES:
        return None if source != "kernels" else "kernels import only kernels"
    if target == "plots":
        return None if source not in ("kernels", "model") else "plots sits above model"
    if source == "plots":
        return None if target == "model" else "plots imports only errors and model"
    if source in ("facade", "main"):
        return None if target != "app" or source == "main" else "the facade does not import the app"
    if target in ("facade", "main"):
        return "checked by test_nothing_imports_the_app" if source != "app" else None
    if source in LAYERS and target in LAYERS:
        if LAYERS.index(target) <= LAYERS.index(source):
            return None
        return f"{source} is below {target} (layers: {' <- '.join(LAYERS)})"
    return f"unknown part of the package ({source} -> {target})"


def test_layers_are_imported_downwards_only():
    violations = []
    for imp in INTERNAL:
        source, target = room(imp.source), room(imp.target)
        rule = allowed(source, target)
        if rule and not rule.startswith("checked by"):
            violations.append(f"{imp.where()} -- {rule}")
        if source == "plots" and target == "model" and not imp.in_function:
            violations.append(f"{imp.where()} -- plots imports model only inside functions (lazily)")
    assert not violations, report(violations)


def _cycles(edges):
    """Strongly connected components with more than one node (Tarjan), each sorted."""
    index, low, stack, on_stack, components = {}, {}, [], set(), []
    counter = [0]

    def visit(node):
        index[node] = low[node] = counter[0]
        counter[0] += 1
        stack.append(node)
        on_stack.add(node)
        for successor in sorted(edges.get(node, ())):
            if successor not in index:
                visit(successor)
                low[node] = min(low[node], low[successor])
            elif successor in on_stack:
                low[node] = min(low[node], index[successor])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for node in sorted(edges):
        if node not in index:
            visit(node)
    return components


def _check_acyclic(key):
    edges, witnesses = {}, {}
    for imp in INTERNAL:
        source, target = key(imp.source), key(imp.target)
        if source != target:
            edges.setdefault(source, set()).add(target)
            witnesses.setdefault((source, target), imp)
    violations = []
    for component in _cycles(edges):
        # report one shortest cycle of the component: the imports to cut, not every edge inside it
        path = _shortest_cycle(component[0], {n: edges[n] & set(component) for n in component})
        ring = " -> ".join(path + [path[0]])
        for source, target in zip(path, path[1:] + path[:1]):
            violations.append(f"{witnesses[source, target].where()} -- in the cycle {ring}")
    return violations


def _shortest_cycle(start, edges):
    """The shortest path start -> ... -> start (breadth first), as the list of nodes from start."""
    parents, frontier = {start: None}, [start]
    while frontier:
        following = []
        for node in frontier:
            for successor in sorted(edges[node]):
                if successor == start:
                    path = [node]
                    while parents[path[-1]] is not None:
                        path.append(parents[path[-1]])
                    return path[::-1]
                if successor not in parents:
                    parents[successor] = node
                    following.append(successor)
        frontier = following
    raise AssertionError("a strongly connected component always has a cycle")


def test_no_cycle_between_subpackages():
    violations = _check_acyclic(room)
    assert not violations, report(violations)


def test_no_cycle_between_modules():
    violations = _check_acyclic(lambda module: module)
    assert not violations, report(violations)


def test_private_names_and_modules_stay_home():
    violations = []
    for imp in INTERNAL:
        if imp.name and imp.name.startswith("_") and not imp.name.startswith("__") and imp.target != imp.source:
            violations.append(f"{imp.where()} -- private name {imp.name} of {imp.target}")
        parts = imp.target.split(".")
        for depth, part in enumerate(parts):
            if part.startswith("_") and not part.startswith("__"):
                home = ".".join(parts[:depth])
                if not (imp.source == home or imp.source.startswith(home + ".")):
                    violations.append(f"{imp.where()} -- private module {imp.target} imported from outside {home}")
    assert not violations, report(violations)


def _defined_names(module):
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                names.update(n.id for n in ast.walk(target) if isinstance(n, ast.Name))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((alias.asname or alias.name).split(".")[0] for alias in node.names)
        elif isinstance(node, (ast.If, ast.Try)):
            # names bound under a module-level guard (try: import ... except ...) count too
            for inner in ast.walk(node):
                if isinstance(inner, (ast.FunctionDef, ast.ClassDef)):
                    names.add(inner.name)
                elif isinstance(inner, ast.Name) and isinstance(inner.ctx, ast.Store):
                    names.add(inner.id)
                elif isinstance(inner, (ast.Import, ast.ImportFrom)):
                    names.update((a.asname or a.name).split(".")[0] for a in inner.names)
    return names


@pytest.mark.parametrize("kind", ["modules", "names"])
def test_every_internal_import_exists(kind):
    violations = []
    for imp in INTERNAL:
        if imp.target not in MODULES:
            if kind == "modules":
                violations.append(f"{imp.where()} -- no module {imp.target}")
        elif kind == "names" and imp.name is not None and imp.name != "*" and imp.name not in _defined_names(imp.target):
            violations.append(f"{imp.where()} -- {imp.target} defines no {imp.name}")
    assert not violations, report(violations)


def test_the_rules_catch_what_they_are_meant_to():
    # the checker itself, on made-up imports: each rule must be able to fail
    assert allowed("kernels", "model")
    assert allowed("kernels", "errors")
    assert allowed("model", "simulation")
    assert allowed("fitting", "diagnosis")
    assert allowed("errors", "model")
    assert allowed("progress", "errors") and allowed("kernels", "progress") and not allowed("fitting", "progress")
    assert allowed("plots", "fitting")
    assert allowed("model", "plots")
    assert allowed("simulation", "fitting") and not allowed("fitting", "simulation")
    assert not allowed("simulation", "plots") and not allowed("app", "synthetic")
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
    assert _shortest_cycle("a", {"a": {"b", "c"}, "b": {"c"}, "c": {"a"}}) == ["a", "c"]


#: Longest function body (lines, docstring included) allowed outside the fused step loop.
MAX_FUNCTION_LINES = 120
#: The fused step loop must stay shorter than the 309-line ``run_lock_logic`` it replaced.
STEP_LOOP = ("hybridsim.kernels.lock", "_step_loop")
MAX_STEP_LOOP_LINES = 308
#: The closure that builds the loop twice (with the hooks' code and without) holds it, and little else.
STEP_LOOP_FACTORY = ("hybridsim.kernels.lock", "_step_loop_for")
MAX_FACTORY_LINES_BESIDE_THE_LOOP = 20


def function_lengths():
    """(module, function name, lines) of every function in the package."""
    rows = []
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                rows.append((name, node.name, node.end_lineno - node.lineno + 1))
    return rows


def test_functions_stay_short_and_the_step_loop_shorter_than_before():
    lengths = function_lengths()
    too_long = [f"{module}.{function}: {lines} lines" for module, function, lines in lengths
                if (module, function) not in (STEP_LOOP, STEP_LOOP_FACTORY) and lines > MAX_FUNCTION_LINES]
    assert not too_long, report(too_long)
    loop = [lines for module, function, lines in lengths if (module, function) == STEP_LOOP]
    assert len(loop) == 1 and loop[0] <= MAX_STEP_LOOP_LINES, loop
    factory = [lines for module, function, lines in lengths if (module, function) == STEP_LOOP_FACTORY]
    assert len(factory) == 1 and factory[0] - loop[0] <= MAX_FACTORY_LINES_BESIDE_THE_LOOP, (factory, loop)


def test_kernel_caches_are_dropped_when_any_kernel_source_changes(tmp_path):
    import hybridsim

    kernels = tmp_path / "kernels"
    cache = kernels / "__pycache__"
    cache.mkdir(parents=True)
    (kernels / "lock.py").write_text("A = 1\n")
    (kernels / "batch.py").write_text("B = 1\n")
    hybridsim._drop_stale_kernel_caches(kernels)
    compiled = [cache / "batch.run_lock_batch-17.py311.nbi", cache / "batch.run_lock_batch-17.py311.1.nbc"]
    for path in compiled:
        path.write_bytes(b"compiled")
    hybridsim._drop_stale_kernel_caches(kernels)  # nothing changed: the caches stay
    assert all(path.exists() for path in compiled)
    # an edit of another kernel's file (which numba does not see from batch.py) drops them all
    (kernels / "lock.py").write_text("A = 2\n")
    hybridsim._drop_stale_kernel_caches(kernels)
    assert not any(path.exists() for path in compiled)
    assert (cache / "kernel_sources.sha256").exists()
