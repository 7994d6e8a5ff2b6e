"""How long the test suite takes as CI runs it: a clean clone, an empty compilation cache, every test.

    python -m benchmarks.speed.pytest_time                    # HEAD of this checkout, cold
    python -m benchmarks.speed.pytest_time --warm             # then once more on the cache the first run filled
    python -m benchmarks.speed.pytest_time --top 40 -- -k report   # more rows; pytest arguments after --

Clones the committed HEAD (`git clone`, so uncommitted changes are not measured) into a temporary folder and
runs `python -m pytest --durations=0` there, as `.ci/run` does, with that clone first on PYTHONPATH (the
tests' own run workers import it too) and none of the user's RLPD_/JAX cache, store or OGBench variables.
The run is cold because the clone is new: the tests keep their compiled programs in the clone's
`.pytest_cache/d/rlpd-xla` (tests/conftest.py), empty at first. `--warm` runs a second time in the same clone,
on the programs the first run kept: the figure a contributor sees from their second `pytest` on.

Prints the wall time, pytest's own total and outcome line, the slowest tests, and the seconds per test file
(setup + call + teardown, summed over the xdist workers, so a file's figure is CPU-side time, not wall). The
last line is the record as JSON. Wall time depends on the CPU (named in the record) and on what else runs.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from benchmarks.speed.quickstart_split import cpu_name

ROOT = Path(__file__).resolve().parents[2]

DURATION = re.compile(r"^\s*(?P<s>\d+(?:\.\d+)?)s\s+(?P<phase>setup|call|teardown)\s+(?P<test>\S+)")
OUTCOME = re.compile(r"^=*\s*(?P<line>\d+ (?:passed|failed|skipped|errors?|deselected|xfailed|xpassed)\b.*?"
                     r"\bin (?P<s>\d+(?:\.\d+)?)s\b.*?)\s*=*\s*$")


def parse_pytest(output: str) -> dict:
    """pytest's `--durations` rows and outcome line, as tests (seconds per phase), files and the total."""
    tests: dict[str, dict[str, float]] = defaultdict(dict)
    outcome = None
    for line in output.splitlines():
        if match := DURATION.match(line):
            tests[match["test"]][match["phase"]] = float(match["s"])
        elif match := OUTCOME.search(line):
            outcome = {"line": match["line"].strip(), "pytest_s": float(match["s"])}
    files: dict[str, float] = defaultdict(float)
    for test, phases in tests.items():
        files[test.split("::", 1)[0]] += sum(phases.values())
    counts = {}
    if outcome:
        for number, word in re.findall(r"(\d+) (passed|failed|skipped|errors?|xfailed|xpassed|deselected)",
                                       outcome["line"]):
            counts[word.rstrip("s") if word.startswith("error") else word] = int(number)
    return {"tests": {t: dict(p) for t, p in tests.items()}, "files": dict(files), "outcome": outcome,
            "counts": counts}


def clone(checkout: Path, into: Path) -> str:
    subprocess.run(["git", "clone", "--quiet", "--no-hardlinks", str(checkout), str(into)], check=True)
    return subprocess.run(["git", "-C", str(into), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()


def run_pytest(clone_dir: Path, work: Path, pytest_args: list[str]) -> tuple[float, int, str]:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("RLPD_", "JAX_COMPILATION", "JAX_PERSISTENT", "MINARI_", "OGBENCH_"))}
    env["PYTHONPATH"] = os.pathsep.join([str(clone_dir), *filter(None, [os.environ.get("PYTHONPATH")])])
    env["RLPD_CACHE_DIR"] = str(work / "cache")
    env["MINARI_DATASETS_PATH"] = str(work / "minari")
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pytest", "--durations=0", "-q",
                           *pytest_args], cwd=clone_dir, env=env, capture_output=True, text=True)
    return time.perf_counter() - start, proc.returncode, proc.stdout + proc.stderr


def summary(label: str, wall: float, rc: int, parsed: dict, top: int) -> dict:
    outcome = parsed["outcome"] or {"line": "no outcome line (see the log)", "pytest_s": None}
    print(f"\n== {label}: {wall:,.0f} s wall, pytest says: {outcome['line']} (exit {rc})")
    rows = sorted(((sum(p.values()), t) for t, p in parsed["tests"].items()), reverse=True)
    print(f"\nslowest {min(top, len(rows))} tests (setup + call + teardown, s):")
    for seconds, test in rows[:top]:
        print(f"  {seconds:7.1f}  {test}")
    files = sorted(((s, f) for f, s in parsed["files"].items()), reverse=True)
    total = sum(s for s, _ in files) or 1.0
    print(f"\nseconds per test file (summed over the xdist workers: {total:,.0f} s in all):")
    for seconds, name in files:
        print(f"  {seconds:7.1f}  {100 * seconds / total:5.1f} %  {name}")
    return {"wall_s": round(wall, 1), "exit_code": rc, "pytest_s": outcome["pytest_s"], "counts": parsed["counts"],
            "summed_test_s": round(total, 1),
            "slowest": [{"test": t, "s": round(s, 2)} for s, t in rows[:top]],
            "files": {f: round(s, 1) for s, f in files}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkout", type=Path, default=ROOT, help="the git checkout whose HEAD is timed")
    parser.add_argument("--warm", action="store_true", help="then run again on the compile cache the first run filled")
    parser.add_argument("--top", type=int, default=25, help="how many of the slowest tests to list")
    parser.add_argument("--keep", type=Path, help="keep the clone, logs and caches here instead of a temp dir")
    parser.add_argument("pytest_args", nargs="*", help="extra pytest arguments (after --)")
    args = parser.parse_args(argv)

    work = args.keep or Path(tempfile.mkdtemp(prefix="rlpd-test-time-"))
    work.mkdir(parents=True, exist_ok=True)
    clone_dir = work / "clone"
    if clone_dir.exists():
        shutil.rmtree(clone_dir)
    commit = clone(args.checkout, clone_dir)
    record: dict = {"cpu": cpu_name(), "cores": os.cpu_count(), "commit": commit, "pytest_args": args.pytest_args}
    print(f"test suite of {commit} on {record['cpu']} ({record['cores']} cores), in {clone_dir}")
    labels = ("cold", "warm") if args.warm else ("cold",)
    for label in labels:
        wall, rc, output = run_pytest(clone_dir, work, args.pytest_args)
        (work / f"pytest-{label}.log").write_text(output)
        record[label] = summary(label, wall, rc, parse_pytest(output), args.top)
    print(f"\nlogs: {work}/pytest-*.log")
    print(json.dumps(record))
    if args.keep is None:
        shutil.rmtree(clone_dir, ignore_errors=True)
    return max(record[label]["exit_code"] for label in labels)


if __name__ == "__main__":
    raise SystemExit(main())
