"""The layering of docs/architecture.md holds: import-linter's contracts in pyproject.toml, run as CI runs
the tests, so a change that closes an import circle or imports upward fails here."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_import_contracts_are_kept():
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    if not Path(exe).exists():
        pytest.fail("lint-imports is not installed: pip install -e '.[test]' (import-linter)")
    done = subprocess.run([exe, "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]
    assert "0 broken" in done.stdout


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("rlpd_cli"):
            out += [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            out += [a.name for a in node.names if a.name.startswith("rlpd_cli")]
    return out


def test_the_contract_would_catch_an_upward_import(tmp_path):
    """The layers contract is not vacuous: the same check on a copy of the package with one upward import
    (a learner importing the training loop) fails."""
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    copy = tmp_path / "repo"
    shutil.copytree(ROOT / "rlpd_cli", copy / "rlpd_cli", ignore=shutil.ignore_patterns("__pycache__", "*.msgpack",
                                                                                        "*.npz", "*.json"))
    shutil.copy(ROOT / "pyproject.toml", copy / "pyproject.toml")
    config = copy / "rlpd_cli" / "agents" / "config.py"
    config.write_text(config.read_text() + "\nfrom rlpd_cli import train  # noqa: E402,F401\n")
    done = subprocess.run([exe, "--no-cache"], cwd=copy, capture_output=True, text=True, timeout=300,
                          env={"PYTHONPATH": str(copy), "PATH": str(Path(sys.executable).parent)})
    assert done.returncode != 0 and "BROKEN" in done.stdout, done.stdout[-3000:]
    assert "rlpd_cli.agents.config -> rlpd_cli.train" in done.stdout


def test_the_cli_calls_the_api_only():
    """One front door: every command goes through rlpd_cli.api, so a script can do what the CLI does."""
    allowed = ("rlpd_cli.api", "rlpd_cli.errors", "rlpd_cli.output", "rlpd_cli.__version__")
    wrong = [m for m in _imports(ROOT / "rlpd_cli" / "cli.py") if not m.startswith(allowed)]
    assert not wrong, f"cli.py imports {wrong}; call them through rlpd_cli/api.py"
