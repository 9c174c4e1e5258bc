"""Layering the import-linter contract cannot see: no module imports another's private
names (``from pkg.mod import _name``). The package-level contracts (what each package
may import, private modules, no cycles) are in pyproject.toml and run by ``make test``
as ``lint-imports``; the last test runs them too when import-linter is installed."""

import ast
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("uncertain_objects", "detector", "sim_harness")


def _private_imports(path: Path, root: Path = ROOT) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    own = ".".join(path.relative_to(root).with_suffix("").parts)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 \
                and node.module.split(".")[0] in PACKAGES and node.module != own:
            for alias in node.names:
                name = alias.name
                if name.startswith("_") and not (name.startswith("__") and name.endswith("__")):
                    found.append(f"{own}:{node.lineno} imports {name} from {node.module}")
    return found


def test_the_scan_finds_a_private_import(tmp_path):
    (tmp_path / "sim_harness").mkdir()
    bad = tmp_path / "sim_harness" / "probe.py"
    bad.write_text("from uncertain_objects.collision import _pad, __all__\n"
                   "from sim_harness.probe import _own\n")
    assert _private_imports(bad, tmp_path) == [
        "sim_harness.probe:1 imports _pad from uncertain_objects.collision"]


def test_no_module_imports_another_modules_private_names():
    found = [hit for pkg in PACKAGES for path in sorted((ROOT / pkg).rglob("*.py"))
             for hit in _private_imports(path)]
    assert found == []


@pytest.mark.skipif(shutil.which("lint-imports") is None and not
                    (ROOT / ".venv" / "bin" / "lint-imports").exists(),
                    reason="import-linter is not installed")
def test_import_contracts_hold():
    exe = shutil.which("lint-imports") or str(ROOT / ".venv" / "bin" / "lint-imports")
    res = subprocess.run([exe, "--no-cache"], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stdout[-3000:]
