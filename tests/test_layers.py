"""The import graph of nssjax: no cycles between modules, no import of a higher layer from a lower one.

The graph is read from the source with ``ast`` (every ``import`` and ``from ... import`` of an nssjax
module, at any depth: lazy imports inside functions count). Package ``__init__.py`` files are facades:
their own imports are left out, and an import through a facade (``from nssjax.sequence import Motion``)
is an edge to the module the name comes from (``nssjax.sequence.motion``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import nssjax

ROOT = Path(nssjax.__file__).parent

# Low to high. A module may import its own layer (cycles are checked apart) and the layers below it.
# Each entry is a module or a package prefix; the longest matching prefix gives a module's layer.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("nssjax.errors", "nssjax._startup"),  # _startup: standard library only (the CLI's Ctrl-C handler)
    (
        "nssjax.types", "nssjax.geometry", "nssjax._progress", "nssjax.frozenmap", "nssjax.cache", "nssjax.constraints",
        "nssjax.buckets",
    ),
    ("nssjax.compiled",),  # JAX's compiled programs against the kernel's limit on mappings (jax only)
    ("nssjax.io.atomic",),
    ("nssjax.capture",),
    ("nssjax.manifold",),
    ("nssjax.skeleton",),
    ("nssjax.kinematics",),
    ("nssjax.io.bvh",),  # the BVH format (rotations from kinematics); Motion.save_bvh writes it
    ("nssjax.io.bvh_map",),  # humanoid joints of a BVH hierarchy by structure (synth and sim share it)
    ("nssjax.refine",),
    ("nssjax.sequence.settings",),  # SequenceConfig, below Config (Config.sequence holds one)
    ("nssjax.config",),  # the pipeline's settings, composed of the stages' settings
    ("nssjax.sequence",),
    ("nssjax.pipeline",),
    ("nssjax.frames_batched",),  # the frames of a sequence batched by size bucket (Config.frame_batching)
    ("nssjax.sequence.run",),  # run_sequence: pipeline.run on every frame, then the sequence pass
    ("nssjax.io",),
    ("nssjax.synth",),
    ("nssjax.evaluation",),  # scores against synthetic ground truth
    ("nssjax.sim",),
    ("nssjax.viz",),
    ("nssjax.baselines",),
    ("nssjax.demo",),
    ("nssjax.settings_file",),  # every settings object as one TOML file (the commands' --config)
    ("nssjax.runner",),  # one sequence from its input file to its outputs and run report (nssjax run, nssjax batch)
    ("nssjax.cli", "nssjax.capture.cli", "nssjax.capture.calibrate_cli", "nssjax.sim.cli", "nssjax.batch"),
    ("nssjax.__main__",),  # python -m nssjax
)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES: dict[str, Path] = {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}
PACKAGES = {m for m, p in MODULES.items() if p.name == "__init__.py"}
_TREES: dict[str, ast.Module] = {m: ast.parse(p.read_text(encoding="utf-8"), str(p)) for m, p in MODULES.items()}


def _imports(module: str) -> list[tuple[str, str | None, int]]:
    """``(imported module, imported name or None, line)`` for every nssjax import in ``module``."""
    base = module if module in PACKAGES else module.rpartition(".")[0]
    out = []
    for node in ast.walk(_TREES[module]):
        if isinstance(node, ast.Import):
            out += [(a.name, None, node.lineno) for a in node.names if a.name.split(".")[0] == "nssjax"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = base.split(".")
                target = ".".join(parts[: len(parts) - node.level + 1] + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "nssjax":
                out += [(target, a.name, node.lineno) for a in node.names]
    return out


def _defines(module: str, name: str) -> bool:
    for node in _TREES[module].body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and node.name == name:
            return True
        targets = (
            node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        )
        if any(isinstance(t, ast.Name) and t.id == name for t in targets):
            return True
    return False


def _through_facade(package: str, name: str | None, seen: frozenset[tuple[str, str | None]] = frozenset()) -> set[str]:
    """The modules behind ``from package import name`` (every module the facade imports when ``name``
    is None or cannot be traced)."""
    if name is not None and f"{package}.{name}" in MODULES:
        return _resolve(f"{package}.{name}", None, seen)
    facade = _imports(package)
    if name is not None:
        exact = [(t, n) for t, n, _ in facade if n == name]
        star = [t for t, n, _ in facade if n == "*" and (t in PACKAGES or _defines(t, name))]
        if exact or star:
            return set().union(*(_resolve(t, n, seen) for t, n in exact + [(t, None) for t in star]))
        if _defines(package, name):
            return set()  # defined in the facade itself (e.g. __version__)
    return set().union(set(), *(_resolve(t, n, seen) for t, n, _ in facade))


def _resolve(target: str, name: str | None, seen: frozenset[tuple[str, str | None]] = frozenset()) -> set[str]:
    """The non-facade modules that ``from target import name`` (or ``import target``) depends on."""
    if target not in MODULES:
        raise AssertionError(f"import of a module that does not exist: {target}")
    if target not in PACKAGES:
        return {target}
    if (target, name) in seen:
        return set()
    return _through_facade(target, name, seen | {(target, name)})


def import_graph() -> dict[str, dict[str, int]]:
    """``{module: {imported module: first line}}`` over nssjax's non-facade modules."""
    graph: dict[str, dict[str, int]] = {}
    for module in MODULES:
        if module in PACKAGES:
            continue
        edges = graph.setdefault(module, {})
        for target, name, line in _imports(module):
            for dep in _resolve(target, name):
                if dep != module:
                    edges[dep] = min(line, edges.get(dep, line))
    return graph


def layer_of(module: str) -> int:
    best, layer = -1, None
    for i, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, layer = len(prefix), i
    if layer is None:
        raise AssertionError(f"{module} has no layer: add it to LAYERS in {__file__}")
    return layer


def strongly_connected(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """Tarjan's strongly connected components of more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _edge(graph: dict[str, dict[str, int]], a: str, b: str) -> str:
    return f"{a} -> {b} ({MODULES[a].relative_to(ROOT.parent)}:{graph[a][b]})"


def test_every_module_has_a_layer():
    for module in MODULES.keys() - PACKAGES:
        layer_of(module)


def test_no_import_cycles():
    graph = import_graph()
    cycles = strongly_connected(graph)
    report = [
        "\n  ".join(_edge(graph, a, b) for a in component for b in sorted(graph[a]) if b in component)
        for component in cycles
    ]
    assert not cycles, "import cycles:\n  " + "\n\n  ".join(report)


def test_no_import_of_a_higher_layer():
    graph = import_graph()
    bad = [
        f"{_edge(graph, a, b)}: layer {layer_of(a)} imports layer {layer_of(b)}"
        for a in sorted(graph)
        for b in sorted(graph[a])
        if layer_of(b) > layer_of(a)
    ]
    assert not bad, "imports against the layer order (low to high: see LAYERS):\n  " + "\n  ".join(bad)


def test_facades_are_traced():
    """The graph sees through the facades: the check itself cannot silently go blind."""
    graph = import_graph()
    assert {"nssjax.sequence.motion", "nssjax.sequence.run"} <= graph["nssjax.demo"].keys()  # from .sequence import
    assert "nssjax.synth.skeleton" in graph["nssjax.evaluation.curve"]  # a lazy import inside a function
    assert _resolve("nssjax.sequence", "Motion") == {"nssjax.sequence.motion"}
    assert _resolve("nssjax.kinematics", "quaternion_to_matrix") == {"nssjax.kinematics.rotations"}


def test_config_imports_nothing_of_the_sequence_pass():
    """``nssjax.config`` imports ``nssjax.sequence.settings`` (``Config.sequence``), which runs the
    ``nssjax.sequence`` facade first: the facade must not import the pass (``run`` imports
    ``nssjax.config``: a cycle at import time). Imported in a fresh interpreter past
    ``nssjax/__init__.py``, which imports everything."""
    import subprocess
    import sys

    code = (
        "import sys, types\n"
        f"stub = types.ModuleType('nssjax'); stub.__path__ = [{str(ROOT)!r}]; sys.modules['nssjax'] = stub\n"
        "import nssjax.config\n"
        "print(' '.join(sorted(m for m in sys.modules if m.startswith('nssjax.'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert "nssjax.config" in out and "nssjax.sequence.settings" in out
    pass_modules = [m for m in out if m.startswith("nssjax.sequence.") and m not in SEQUENCE_BELOW_CONFIG]
    assert not pass_modules, f"importing nssjax.config imports the sequence pass: {pass_modules}"
    assert "nssjax.pipeline" not in out


# what the nssjax.sequence facade imports before run_sequence is asked for (none imports nssjax.config)
SEQUENCE_BELOW_CONFIG = {
    "nssjax.sequence.settings", "nssjax.sequence.filtering", "nssjax.sequence.butterworth", "nssjax.sequence.motion",
}
