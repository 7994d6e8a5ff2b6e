"""Learner time per run of each variant of a suite, phase by phase: what RLPD, Cal-QL, WSRL and IQL + fine-tuning
cost at a suite's own settings (docs/results/after-rlpd.md, docs/suites.md).

    python -m benchmarks.speed.learner_cost_per_phase suites/after-rlpd.yaml
    python -m benchmarks.speed.learner_cost_per_phase suites/after-rlpd-antmaze.yaml --calls 2 --rounds 2   # paper scale

For every task and variant of the suite (seed 0, resolved exactly as `rlpd run` resolves it), one jitted
`rlpd_cli.agents.update` call of each phase's learner is timed on a random batch of the task's shapes: the
pre-training learner (Cal-QL, IQL, or WSRL's Cal-QL / CQL on its own ensemble), `budget.pretrain_steps` calls,
and the online learner, one call per env step after the warm-up (`rlpd_cli.train.online_warmup`: RLPD's random
steps, WSRL's frozen-policy steps). The learners are timed in interleaved rounds so that load from other
processes hits them alike; the table gives the median seconds per call and the learner hours of one run,
calls × seconds. Env steps, evaluation and checkpoints are not counted (a few percent at paper scale; the
CPU suites' measured wall times are in docs/results/). Needs the tasks' envs (their obs / action sizes),
not their datasets.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from benchmarks.speed.update_timing import time_updates
from rlpd_cli import agents
from rlpd_cli.plan import plan_suite
from rlpd_cli.specs import load_suite
from rlpd_cli.tasks import get_task
from rlpd_cli.train import online_warmup
from tests.agent_util import make_batch


def units(suite_path: str, tasks: list[str] | None, variants: list[str] | None = None) -> list[dict]:
    """One entry per (task, variant, phase): the config, the task's shapes and the calls a run makes."""
    out = []
    for run in plan_suite(load_suite(suite_path), Path("/nonexistent"), seeds=[0], tasks=tasks, variants=variants):
        spec = run.spec
        task = get_task(spec.task)
        obs, act = task.obs_dim, task.act_dim
        task.close()
        cfg, budget = spec.agent, spec.budget
        common = {"task": spec.task.name, "variant": spec.variant, "obs": obs, "act": act}
        if cfg.pretrains and budget.pretrain_steps:
            pre = agents.pretraining_config(cfg)
            out.append({**common, "phase": "pre-training", "learner": pre.algo, "config": pre,
                        "calls": budget.pretrain_steps})
        warmup, _ = online_warmup(spec)
        calls = budget.steps if cfg.offline_only else max(budget.steps - warmup, 0)
        out.append({**common, "phase": "online", "learner": cfg.algo, "config": cfg, "calls": calls})
    return out


def batch_for(config, obs: int, act: int, phase: str = "online") -> dict[str, np.ndarray]:
    if phase == "pre-training":  # Off2On's N members each draw their own rows: N·B per update
        config = config.model_copy(update={"batch_size": agents.pretraining_batch_size(config)})
    batch = make_batch(config, obs, act)
    if config.uses_mc_returns:  # Cal-QL's rows carry V_MC (finite: the bound is computed on every row)
        batch["mc_returns"] = np.zeros_like(batch["rewards"])
    return batch


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("suite")
    parser.add_argument("--tasks", default=None, help="comma-separated subset of the suite's tasks")
    parser.add_argument("--variants", default=None, help="comma-separated subset of the suite's variants")
    parser.add_argument("--calls", type=int, default=10, help="timed calls per learner per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    args = parser.parse_args(argv)

    todo = units(args.suite, args.tasks.split(",") if args.tasks else None,
                 args.variants.split(",") if args.variants else None)
    learners = [agents.create_agent(u["config"], u["obs"], u["act"], seed=0, pretraining=u["phase"] == "pre-training")
                for u in todo]  # each phase's own
    batches = [batch_for(u["config"], u["obs"], u["act"], u["phase"]) for u in todo]
    timing = time_updates(learners, batches, rounds=args.rounds, calls=args.calls)
    load_before = timing.load_before
    rows = []
    for u, s, first, recompiles, batch, agent in zip(todo, timing.s_per_call, timing.first_call_s, timing.recompiles,
                                                     batches, timing.agents, strict=True):
        c = u["config"]
        rows.append({"task": u["task"], "variant": u["variant"], "phase": u["phase"], "learner": u["learner"],
                     "critics": c.ensemble_size, "layer_norm": c.critic_layer_norm,
                     "critic_layers": c.critic_num_layers or c.num_layers, "hidden": c.hidden_dim,
                     "batch": c.batch_size, "rows": batch["rewards"].shape[1],
                     # Off2On's agent says which phase it is; the other learners use one agent type for both
                     "pretraining_agent": not getattr(agent, "finetuning", u["phase"] == "online"),
                     "utd": c.utd, "s_per_call": s, "calls": u["calls"],
                     "hours": s * u["calls"] / 3600, "first_call_s": first,
                     "recompiles": recompiles})
    result = {"suite": args.suite, "load_before": load_before, "load_after": timing.load_after,
              "cpus": os.cpu_count(), "rows": rows}
    print(f"{args.suite}: learner time per run (seed 0), load {load_before:.1f} -> {result['load_after']:.1f} "
          f"on {os.cpu_count()} CPUs")
    print(f"{'task':<24}{'variant':<10}{'phase':<14}{'learner':<14}{'critic':<18}{'batch':>6}{'utd':>4}"
          f"{'s / call':>10}{'calls':>10}{'hours':>9}")
    totals: dict[tuple[str, str], float] = {}
    for r in rows:
        critic = f"{r['critics']} x {r['critic_layers']}x{r['hidden']}{' LN' if r['layer_norm'] else ''}"
        print(f"{r['task']:<24}{r['variant']:<10}{r['phase']:<14}{r['learner']:<14}{critic:<18}{r['batch']:>6}"
              f"{r['utd']:>4}{r['s_per_call']:>10.4f}{r['calls']:>10,}{r['hours']:>9.2f}")
        totals[(r["task"], r["variant"])] = totals.get((r["task"], r["variant"]), 0.0) + r["hours"]
    print("learner hours per run: " + ", ".join(f"{t}/{v} {h:.2f}" for (t, v), h in totals.items()))
    result["hours_per_run"] = {f"{t}/{v}": h for (t, v), h in totals.items()}
    if args.json:
        print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
