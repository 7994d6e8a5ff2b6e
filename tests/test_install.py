"""The product as the README installs it: `pip install -e .`, no extras.

The tests run with the test extras installed, which bring packages (ray, wandb, ...) that the README's
install does not. A module that the product imports only because one of those happens to be there works here
and fails for a user. So these tests start `rlpd` in a Python whose imports are limited to the distributions
that `pip install -e .` installs: pyproject.toml's `dependencies` and, recursively, theirs (markers evaluated,
extras off). A `sitecustomize` module on PYTHONPATH installs the limit in every process, the run workers too.
`python -m benchmarks.speed.quickstart_split --venv DIR` runs the quickstart in a real new virtual environment.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from tests.conftest import TEST_XLA_FLAGS
from tests.test_runner import tiny_suite

ROOT = Path(__file__).resolve().parents[1]

_BLOCKER = textwrap.dedent('''
    """Refuses the top-level modules named in RLPD_BLOCKED_MODULES, as if their distributions were absent."""
    import importlib.abc
    import os
    import sys

    _BLOCKED = frozenset(filter(None, os.environ.get("RLPD_BLOCKED_MODULES", "").split(",")))


    class _NotInstalled(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.partition(".")[0] in _BLOCKED:
                raise ModuleNotFoundError(f"No module named {name!r} (not in the README's install)", name=name)
            return None


    sys.meta_path.insert(0, _NotInstalled())
''')


def readme_distributions() -> set[str]:
    """The canonical names of the distributions `pip install -e .` installs (what is installed of them here)."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    todo = [Requirement(r) for r in project["dependencies"]]
    seen: set[str] = set()
    while todo:
        req = todo.pop()
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue
        name = canonicalize_name(req.name)
        if name in seen:
            continue
        seen.add(name)
        try:
            dist = metadata.distribution(req.name)
        except metadata.PackageNotFoundError:
            continue
        todo.extend(Requirement(r) for r in dist.requires or [])
        # `pkg[extra]` in a requirement pulls that extra's requirements too.
        for extra in req.extras:
            todo.extend(r for r in map(Requirement, dist.requires or [])
                        if r.marker is not None and r.marker.evaluate({"extra": extra}))
    return seen


def blocked_modules() -> set[str]:
    """Top-level modules installed here whose every providing distribution is outside the README's install."""
    allowed = readme_distributions() | {"rlpd"}
    blocked = set()
    for module, dists in metadata.packages_distributions().items():
        if module in sys.stdlib_module_names or not module.isidentifier():
            continue
        if not any(canonicalize_name(d) in allowed for d in dists):
            blocked.add(module)
    return blocked


def readme_env(tmp_path: Path) -> dict[str, str]:
    """os.environ for a subprocess that sees only the README's install, with its own empty compile cache."""
    site = tmp_path / "readme-site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(_BLOCKER)
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}  # the test session's cache settings
    # and its compile-fast flags (conftest.py): this run compiles as a user's does
    env["XLA_FLAGS"] = " ".join(flag for flag in env.get("XLA_FLAGS", "").split() if flag not in TEST_XLA_FLAGS)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")]))
    env["RLPD_BLOCKED_MODULES"] = ",".join(sorted(blocked_modules()))
    env["RLPD_COMPILE_CACHE"] = str(tmp_path / "xla")
    return env


def test_the_limit_refuses_what_only_the_test_extras_install(tmp_path):
    env = readme_env(tmp_path)
    assert "ray" in env["RLPD_BLOCKED_MODULES"].split(",")  # the test extras' own, absent after `pip install -e .`
    probe = ("import importlib\n"
             "for name in ('ray', 'submitit', 'jax', 'minari', 'rlpd_cli'):\n"
             "    try:\n"
             "        importlib.import_module(name); print(name, 'ok')\n"
             "    except ModuleNotFoundError:\n"
             "        print(name, 'missing')\n")
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[:5] == ["ray missing", "submitit missing", "jax ok", "minari ok", "rlpd_cli ok"]


def test_a_readme_install_run_keeps_its_compiled_programs(tmp_path, minari_store):
    """A run in the README's install writes the persistent compilation cache and logs no warning about it."""
    env = readme_env(tmp_path)
    assert not set(TEST_XLA_FLAGS) & set(env["XLA_FLAGS"].split())
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "rlpd_cli", "run", str(tiny_suite(tmp_path, steps=200)),
                             "--out", str(out)], env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    logs = [p.read_text() for p in out.rglob("worker.log")]
    assert len(logs) == 1
    assert not re.search(r"compilation cache|filelock|Warning", logs[0]), logs[0]
    entries = [p for p in (tmp_path / "xla").rglob("*") if p.is_file()]
    assert len(entries) >= 2, "the run compiled but left no program in the persistent cache"


def test_the_quickstart_split_accounts_for_a_real_runs_time(tmp_path, minari_store):
    """benchmarks/speed/quickstart_split.py on a tiny real suite: every part measured, none negative, their sum
    within the workers' lifetime, the compiling and the updates seen."""
    suite = tiny_suite(tmp_path, steps=200)
    result = subprocess.run([sys.executable, "-m", "benchmarks.speed.quickstart_split", str(suite),
                             "--minari", str(minari_store), "--work", str(tmp_path / "work")],
                            cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    record = json.loads(result.stdout.strip().splitlines()[-1])
    parts = record["parts_s"]
    assert record["runs"] == 1 and record["generation_s"] >= 0 and record["launcher_s"] >= 0
    assert all(v >= 0 for v in parts.values()), parts
    assert parts["compile"] > 0 and parts["update"] > 0 and parts["eval"] > 0 and parts["startup"] > 0
    assert sum(parts.values()) <= record["worker_s"] * 1.01
    assert record["wall_s"] >= record["worker_s"] and record["compile_cache_warning"] is False
    assert "updates (the learner's arithmetic)" in result.stdout
