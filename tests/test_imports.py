"""The import graph of ismpc_jax: no cycles, and no reach-ins to another module's underscored names.

The graph is read from the source with ``ast`` (module-level and function-level imports alike), so a
cycle hidden in a function body counts: it still ties the two modules together.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = "ismpc_jax"
ROOT = Path(__file__).resolve().parent.parent / PACKAGE

# Reach-ins other helpers' work removes (module, "target._name"); each entry names who removes it.
ALLOWED_REACH_INS = {
    # qp/structured's cumulative sums used by qp/bordered: qp/ belongs to the QP helper, who gives them public
    # names (or moves them into a shared qp module) in the solver-settings move.
    ("ismpc_jax.qp.bordered", "ismpc_jax.qp.structured._cumsum"),
    ("ismpc_jax.qp.bordered", "ismpc_jax.qp.structured._rcumsum"),
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute module an ``ImportFrom`` names (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(module: str, path: Path, known: set[str]) -> tuple[set[str], list[tuple[str, str]]]:
    """(the ismpc_jax modules ``module`` imports anywhere in its body, its reach-ins (target, where))."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == "__init__.py"
    edges: set[str] = set()
    reach: list[tuple[str, str]] = []
    bound: dict[str, str] = {}  # local name -> ismpc_jax module it is bound to
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] != PACKAGE:
                    continue
                edges.add(alias.name)
                if alias.asname:
                    bound[alias.asname] = alias.name
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, is_package, node)
            if target.split(".")[0] != PACKAGE:
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if sub in known:  # `from pkg import submodule`
                    edges.add(sub)
                    bound[alias.asname or alias.name] = sub
                    continue
                edges.add(target)
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    reach.append((f"{target}.{alias.name}", f"line {node.lineno}"))
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in bound
                and node.attr.startswith("_") and not node.attr.startswith("__")):
            target = bound[node.value.id]
            if target != module:
                reach.append((f"{target}.{node.attr}", f"line {node.lineno}"))
    edges = {e for e in edges if e in known and e != module}
    return edges, reach


def graph() -> tuple[dict[str, set[str]], dict[str, list[tuple[str, str]]]]:
    mods = modules()
    known = set(mods)
    edges, reach = {}, {}
    for name, path in mods.items():
        edges[name], reach[name] = imports_of(name, path, known)
    return edges, reach


def find_cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component of more than one module (Tarjan), each as a sorted list."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_a_hidden_cycle():
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []


def test_function_level_imports_count(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from ismpc_jax import lip\n    return lip._private\n")
    edges, reach = imports_of("ismpc_jax.m", src, {"ismpc_jax.lip", "ismpc_jax"})
    assert edges == {"ismpc_jax.lip"}
    assert [r[0] for r in reach] == ["ismpc_jax.lip._private"]


def test_no_import_cycles():
    edges, _ = graph()
    cycles = find_cycles(edges)
    assert not cycles, "import cycles in ismpc_jax (module-level or inside functions): " + "; ".join(
        " <-> ".join(c) for c in cycles)


def test_no_private_reach_ins():
    _, reach = graph()
    found = sorted((mod, target, where) for mod, items in reach.items() for target, where in items
                   if (mod, target) not in ALLOWED_REACH_INS)
    assert not found, "modules using another module's underscored names (give them public names): " + "; ".join(
        f"{mod} ({where}) -> {target}" for mod, target, where in found)


def test_allow_list_is_current():
    """Every allowed reach-in still exists: an entry whose use is gone must leave the list."""
    _, reach = graph()
    present = {(mod, target) for mod, items in reach.items() for target, _ in items}
    stale = sorted(ALLOWED_REACH_INS - present)
    assert not stale, f"allow-listed reach-ins no longer present (remove them from ALLOWED_REACH_INS): {stale}"


def test_no_package_name_shadows_one_of_its_modules():
    """A package's __init__ must not bind a name that is also one of its submodules (``verify.regions`` the
    function and ``verify/regions.py`` the module): ``import pkg.name as m`` would then give the wrong object."""
    mods = modules()
    clashes = []
    for name, path in mods.items():
        if path.name != "__init__.py":
            continue
        tree = ast.parse(path.read_text())
        for node in tree.body:
            if isinstance(node, ast.ImportFrom):
                target = _resolve(name, True, node)
                for alias in node.names:
                    bound = alias.asname or alias.name
                    sub = f"{name}.{bound}"
                    if sub in mods and f"{target}.{alias.name}" != sub:
                        clashes.append(f"{name}: {bound} (from {target}) shadows the module {sub}")
            elif isinstance(node, (ast.FunctionDef, ast.ClassDef, ast.Assign)):
                names = [node.name] if not isinstance(node, ast.Assign) else [
                    t.id for t in node.targets if isinstance(t, ast.Name)]
                clashes += [f"{name}: {n} shadows the module {name}.{n}" for n in names if f"{name}.{n}" in mods]
    assert not clashes, "; ".join(clashes)
