"""The benchmark scripts use dgac as a user would: no private module or name of it."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def private_imports(source: str) -> list[str]:
    """The dgac imports of ``source`` that name a private module or name (one starting with ``_``)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names if alias.name.split(".")[0] == "dgac"]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "dgac":
            names = [f"{node.module}.{alias.name}" for alias in node.names]
        else:
            continue
        found += [name for name in names if any(part.startswith("_") for part in name.split("."))]
    return found


def test_private_imports_are_found() -> None:
    source = "import dgac._io\nfrom dgac import _io\nfrom dgac.io import write_text\nfrom dgac.pretraining.clone import _frames\n"
    assert private_imports(source) == ["dgac._io", "dgac._io", "dgac.pretraining.clone._frames"]


def test_benchmarks_import_no_private_module_or_name() -> None:
    scripts = sorted((ROOT / "benchmarks").glob("*.py"))
    assert scripts
    found = {path.name: private_imports(path.read_text()) for path in scripts}
    assert {name: names for name, names in found.items() if names} == {}
