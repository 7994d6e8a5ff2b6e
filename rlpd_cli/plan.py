"""Expand a suite into runs: tasks x variants x seeds, each a fully resolved RunSpec with its run directory."""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlpd_cli.agents.config import resolve_agent
from rlpd_cli.errors import SuiteError
from rlpd_cli.results import RunDir, run_dir_for
from rlpd_cli.specs import RunSpec, Suite, resolve_budget, seed_list, split_variant, variant_budget
from rlpd_cli.tasks import remade_data

# A variant: agent field overrides, plus the ablation factor levels it stands for (empty for plain variants).
Variant = tuple[dict[str, Any], dict[str, str]]


@dataclass(frozen=True)
class PlannedRun:
    spec: RunSpec
    run_dir: RunDir

    @property
    def state(self) -> str:
        return self.run_dir.state if (self.run_dir.path / "run.json").exists() else "new"

    @property
    def done(self) -> bool:
        return self.state == "done"

    @property
    def label(self) -> str:
        return f"{self.spec.task.name}/{self.spec.variant}/seed {self.spec.seed}"


def plan_suite(
    suite: Suite,
    out: Path,
    *,
    seeds: int | list[int] | None = None,
    tasks: list[str] | None = None,
    variants: list[str] | None = None,
    variant_table: dict[str, Variant] | None = None,
) -> list[PlannedRun]:
    """All runs of a suite. `variant_table` replaces the suite's variants (what `rlpd ablate` passes)."""
    table: dict[str, Variant] = variant_table or {name: (fields, {}) for name, fields in suite.variants.items()}
    entries = _select(suite.tasks, [t.name for t in suite.tasks], tasks, "task")
    chosen_variants = _select(list(table), list(table), variants, "variant")
    if isinstance(seeds, int) and seeds < 1:
        raise SuiteError(f"--seeds {seeds}: need at least one seed (a number is a count: --seeds 5 runs seeds 0-4; "
                         f"seed 0 alone is --seeds 0-0)")
    if isinstance(seeds, list) and (not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0):
        raise SuiteError(f"--seeds {seeds}: need a non-empty list of distinct seeds >= 0")
    seeds_to_run = suite.seed_list if seeds is None else seed_list(seeds)
    runs = []
    for entry in entries:
        data = remade_data(entry)
        for name in chosen_variants:
            fields, factors = table[name]
            agent_fields, label = split_variant(fields)
            agent = resolve_agent([suite.agent, entry.agent], agent_fields, suite.overrides.agent)
            budget = resolve_budget(suite, entry, agent, variant_budget(fields))
            for seed in seeds_to_run:
                spec = RunSpec(suite=suite.name, task=entry, variant=name, seed=seed, agent=agent,
                               budget=budget, factors=factors, logging=suite.logging, label=label, data=data)
                runs.append(PlannedRun(spec, RunDir(run_dir_for(out, spec))))
    return runs


def parse_seeds(text: str) -> int | list[int]:
    """`--seeds`: a count N (seeds 0..N-1), an inclusive range A-B, or a list a,b,c. Same run ids either way:
    `--seeds 3-4` plans exactly the seed-3 and seed-4 runs that `--seeds 5` plans."""
    text = text.strip()
    hint = "write a count (--seeds 5 = seeds 0-4), a range (--seeds 3-4) or a list (--seeds 1,2,7)"
    if re.fullmatch(r"\d+", text):
        return int(text)
    if m := re.fullmatch(r"(\d+)\s*-\s*(\d+)", text):
        lo, hi = int(m[1]), int(m[2])
        if lo > hi:
            raise SuiteError(f"--seeds {text}: the range is empty ({lo} > {hi})", hint=hint)
        return list(range(lo, hi + 1))
    if re.fullmatch(r"\d+(\s*,\s*\d+)+,?", text):
        seeds = [int(v) for v in text.split(",") if v.strip()]
        if len(set(seeds)) != len(seeds):
            raise SuiteError(f"--seeds {text}: a seed is listed twice", hint=hint)
        return seeds
    raise SuiteError(f"--seeds {text!r}: not a seed count, range or list", hint=hint)


def _select(items: list[Any], names: list[str], wanted: list[str] | None, what: str) -> list[Any]:
    if not wanted:
        return items
    unknown = [w for w in wanted if w not in names]
    if unknown:
        close = difflib.get_close_matches(unknown[0], names, n=1)
        hint = f"did you mean {close[0]!r}?" if close else f"this suite's {what}s: {', '.join(names)}"
        raise SuiteError(f"--{what}s: unknown {what} {unknown[0]!r} in this suite", hint=hint)
    return [item for item, name in zip(items, names, strict=True) if name in wanted]
