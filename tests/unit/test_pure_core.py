"""The README's rule, enforced: the pure core imports no zenoh, pymavlink, threading or time.

The check is static: every ``import`` statement of every pure-core module is read with ``ast``,
and project modules they import are followed, so a transport pulled in indirectly (a pure module
importing an adapter) is caught too. Lazy imports inside functions count the same as top-level
ones.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
PROJECT = ("protocol", "companion", "simhost")
FORBIDDEN = ("zenoh", "pymavlink", "threading", "time", "_thread", "socket", "subprocess")

# Packages (every module below them) and single modules that form the pure core.
PURE_PACKAGES = (
    "companion.localization",
    "companion.peje",
    "companion.explore",
    "companion.estimation",
    "companion.autopilot",
)
PURE_MODULES = (
    "protocol.geometry",
    "protocol.conditioning",
    "protocol.formation_spec",
    "protocol.formation_cli",
    "protocol.ids",
    "protocol.errors",
    "protocol.autopilot_modes",
    "companion.perceive",
    "companion.round_logic",
    "companion.slots",
    "simhost.sensor",
    "simhost.planner.encoding",
    "simhost.planner.ga",
    "simhost.planner.mission",
    "simhost.planner.metrics",
    "simhost.planner.starts",
    "simhost.planner.noisy",
    "simhost.planner.noise_fitness",
    "simhost.planner.noise_search",
    "simhost.planner.noise_plan",
    "simhost.planner.probe_noisy",
)


def _path_of(module: str) -> Path | None:
    base = ROOT.joinpath(*module.split("."))
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return None


def _imports(module: str, path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            out.add(mod)
            # ``from pkg import sub`` may name a submodule
            out.update(f"{mod}.{alias.name}" for alias in node.names)
    return out


def _pure_roots() -> list[str]:
    roots = list(PURE_MODULES)
    for pkg in PURE_PACKAGES:
        init = _path_of(pkg)
        if init is None:
            continue
        roots.append(pkg)
        for f in sorted(init.parent.rglob("*.py")):
            rel = f.relative_to(ROOT).with_suffix("")
            name = ".".join(rel.parts)
            if name.endswith(".__init__"):
                name = name.removesuffix(".__init__")
            roots.append(name)
    return sorted(set(roots))


def _violations() -> dict[str, list[str]]:
    seen: dict[str, list[str]] = {}  # module -> chain that reached it
    stack = [(m, [m]) for m in _pure_roots()]
    bad: dict[str, list[str]] = {}
    while stack:
        module, chain = stack.pop()
        if module in seen:
            continue
        path = _path_of(module)
        if path is None:
            continue
        seen[module] = chain
        for imp in _imports(module, path):
            top = imp.split(".")[0]
            if top in FORBIDDEN:
                bad.setdefault(" -> ".join(chain), []).append(imp)
            elif top in PROJECT and _path_of(imp) is not None:
                stack.append((imp, [*chain, imp]))
    return bad


def test_pure_core_modules_exist() -> None:
    missing = [m for m in PURE_MODULES if _path_of(m) is None]
    assert not missing, f"pure-core modules listed here but not found: {missing}"


def test_pure_core_imports_no_transport_thread_or_clock() -> None:
    bad = _violations()
    assert not bad, "pure-core modules import transports, threads or clocks:\n" + "\n".join(
        f"  {chain}: {sorted(set(imps))}" for chain, imps in sorted(bad.items())
    )


def test_the_check_catches_a_violation(tmp_path: Path) -> None:
    """The import reader sees direct, from- and lazy (in-function) imports."""
    src = tmp_path / "m.py"
    src.write_text(
        "import numpy\nfrom time import monotonic\n\ndef f():\n    import zenoh\n    return 1\n"
    )
    got = _imports("x.m", src)
    assert {"numpy", "time", "zenoh"} <= got
