"""Only ``protocol/mavlink/`` imports pymavlink: every other module of the project (the vehicle
simulator included) goes through its codec and client.

Static check with ``ast`` of every ``.py`` under protocol/, companion/, simhost/, benchmarks/ and
scripts/ (tests may import pymavlink to check the adapter against it). Lazy imports inside
functions and ``importlib.import_module("pymavlink...")`` count the same.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
CHECKED = ("protocol", "companion", "simhost", "benchmarks", "scripts")
ALLOWED = ROOT / "protocol" / "mavlink"


def _pymavlink_imports(path: Path) -> list[str]:
    """``line: statement`` of every import of pymavlink in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    hits = []
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            names = [node.module or ""]
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", ""))
            in ("import_module", "__import__")
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            names = [node.args[0].value]
        if any(n == "pymavlink" or n.startswith("pymavlink.") for n in names):
            hits.append(f"{node.lineno}: {ast.unparse(node)}")
    return hits


def _files() -> list[Path]:
    out = []
    for top in CHECKED:
        out += sorted((ROOT / top).rglob("*.py"))
    return out


def test_only_the_mavlink_package_imports_pymavlink() -> None:
    files = _files()
    assert len(files) > 50  # the tree was found
    bad = {
        str(f.relative_to(ROOT)): hits
        for f in files
        if not f.is_relative_to(ALLOWED) and (hits := _pymavlink_imports(f))
    }
    assert not bad, f"pymavlink imported outside protocol/mavlink/: {bad}"


def test_the_mavlink_package_does_import_it() -> None:
    """The check sees the real imports (else it would pass vacuously)."""
    hits = [h for f in sorted(ALLOWED.glob("*.py")) for h in _pymavlink_imports(f)]
    assert any("pymavlink.dialects.v20" in h for h in hits), hits


def test_the_check_catches_every_import_form(tmp_path: Path) -> None:
    src = tmp_path / "m.py"
    src.write_text(
        "import pymavlink\n"
        "from pymavlink.dialects.v20 import common\n"
        "import os\n"
        "def f():\n"
        "    from pymavlink import mavutil\n"
        "    import importlib\n"
        "    return importlib.import_module('pymavlink.mavutil')\n"
    )
    assert [h.split(":")[0] for h in _pymavlink_imports(src)] == ["1", "2", "5", "7"]
