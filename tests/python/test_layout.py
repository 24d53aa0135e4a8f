"""The Python package's layout: rooms on floors. Every import inside `heli2dof` goes to the same
room or a room on a lower floor, and no modules import each other, directly or round a cycle
(imports inside functions count: they are how a cycle hides)."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[2] / "python" / "heli2dof"
# The rooms, lowest floor first; a room imports only from its own floor and below.
FLOORS = [
    {"cmdline"},
    {"spec"},
    {"fmi"},
    {"masters"},
    {"scenarios"},
    {"limit"},
    {"study"},
    {"tune", "identify"},
    {"bench", "dist"},
    {"cli", "__main__", "__init__"},
]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, modules: set[str]) -> set[str]:
    """The package's modules that `path` imports, anywhere in it."""
    me = module_name(path)
    pkg = me if path.name == "__init__.py" else me.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            for alias in node.names:
                full = f"{base}.{alias.name}"
                found.add(full if full in modules else base)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    return {m for m in found if m in modules and m != me}


def graph() -> dict[str, set[str]]:
    files = sorted(PKG.rglob("*.py"))
    modules = {module_name(f) for f in files}
    return {module_name(f): imports(f, modules) for f in files}


def room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def floor(r: str) -> int:
    return next(i for i, rooms in enumerate(FLOORS) if r in rooms)


def test_every_module_is_in_a_room_with_a_docstring() -> None:
    g = graph()
    assert len(g) > 40
    rooms = {room(m) for m in g}
    assert rooms <= set().union(*FLOORS), rooms - set().union(*FLOORS)
    for r in rooms - {"cli", "__main__", "__init__"}:
        init = PKG / r / "__init__.py"
        doc = ast.get_docstring(ast.parse(init.read_text())) if init.exists() else None
        assert doc and len(doc) > 80, f"heli2dof/{r}/ has no paragraph saying what it is"
    top = sorted(p.name for p in PKG.glob("*.py"))
    assert top == ["__init__.py", "__main__.py", "cli.py"], top


def test_imports_go_down_the_floors() -> None:
    up = [(a, b) for a, deps in graph().items() for b in deps
          if room(a) != room(b) and floor(room(b)) > floor(room(a))]
    assert up == [], f"imports climbing to a higher floor: {up}"


def test_no_modules_import_each_other() -> None:
    g = graph()
    # Tarjan's strongly connected components: any with two or more modules is a cycle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in g:
        if v not in index:
            visit(v)
    assert cycles == [], f"modules that import each other: {cycles}"


def test_every_path_into_the_package_named_in_the_sources_and_docs_exists() -> None:
    """A module that moves leaves no stale `python/heli2dof/...` behind in the Rust sources, the
    docs, the scripts or the package itself (a default path of heli-cosim, a doc comment)."""
    import re
    import subprocess

    root = PKG.parents[1]
    files = subprocess.run(["git", "ls-files", "*.rs", "*.py", "*.md", "*.toml", "*.c", ".ci/*"], cwd=root,
                           capture_output=True, text=True, check=True).stdout.split()
    stale = []
    for f in files:
        for p in set(re.findall(r"python/heli2dof/[A-Za-z0-9_/.-]*[A-Za-z0-9_]", (root / f).read_text(errors="replace"))):
            if not (root / p).exists():
                stale.append(f"{f}: {p}")
    assert stale == [], stale


def test_no_compiled_binary_is_tracked() -> None:
    """Binaries are built, never committed: a probe's host executables once landed at the root.
    ELF and PE headers are looked for in every tracked file."""
    import subprocess

    root = PKG.parents[1]
    files = subprocess.run(["git", "ls-files", "-z"], cwd=root, capture_output=True, check=True).stdout.split(b"\0")
    binaries = []
    for f in filter(None, files):
        p = root / f.decode()
        if p.is_file():
            with open(p, "rb") as fh:
                head = fh.read(4)
                if head == b"\x7fELF" or head[:2] == b"MZ" or p.suffix in (".so", ".dll", ".exe"):
                    binaries.append(f.decode())
    assert binaries == [], f"tracked binaries: {binaries}"
    assert len(files) > 100
