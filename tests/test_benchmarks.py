"""The learner benchmarks still run and print what their README promises (tiny sizes: a smoke test, not a
measurement; real figures come from running them at full size, see docs/results/speed.md)."""

from __future__ import annotations

import datetime as dt
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--hidden-dim", "16", "--batch-size", "8", "--utd", "2"]


def run_json(module: str, *args: str) -> dict:
    proc = subprocess.run([sys.executable, "-m", f"benchmarks.speed.{module}", *args, "--json"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("config", ["antmaze", "quickstart", "sac"])
def test_learner_throughput_prints_its_json_contract(config):
    result = run_json("learner_throughput", "--config", config, *TINY, "--calls", "2", "--repeats", "1")
    for key in ("s_per_env_step", "compile_s", "recompiles", "gflops_per_s", "ceiling_gflops_per_s",
                "fraction_of_ceiling", "s_per_env_step_at_ceiling"):
        assert key in result, key
    assert result["recompiles"] == 0
    assert result["metrics_finite"] is True
    assert result["s_per_env_step"] > 0 and result["ceiling_gflops_per_s"] > 0
    assert result["s_per_env_step_at_ceiling"] < result["s_per_env_step"] * 10


@pytest.mark.parametrize("config", ["antmaze", "quickstart"])
def test_learner_breakdown_times_every_part(config):
    result = run_json("learner_breakdown", "--config", config, *TINY, "--rounds", "1", "--calls", "2")
    assert set(result["per_critic_step_ms"]) == {"actor on s' (ã' ~ π)", "target (Z critics on s', ã')",
                                                 "critic loss + grad", "critic Adam", "Polyak"}
    assert all(ms > 0 for ms in result["per_critic_step_ms"].values())
    assert result["measured_update_ms"] > 0 and result["predicted_update_ms"] > 0


FLOPS_CHECK = """
import sys, json
sys.argv = ["x"]
from benchmarks.speed import learner_throughput as lt
from rlpd_cli.agents import create_agent, sac
from rlpd_cli.agents.config import AgentConfig
out = {}
for name in ("antmaze", "locomotion", "quickstart", "sac"):
    obs, act, overrides = lt.CONFIGS[name]
    config = AgentConfig(**{**overrides, "hidden_dim": 64, "batch_size": 32, "utd": 1, "critic_layer_norm": False})
    agent = create_agent(config, obs, act, seed=0)
    cost = sac.update.lower(agent, lt.random_batch(config, obs, act, seed=0)).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    out[name] = [lt.update_flops(config, obs, act), cost["flops"]]
print(json.dumps(out))
"""


def test_update_flops_agrees_with_xlas_own_count():
    """The analytic matmul count behind GFLOP/s is checked against XLA's cost analysis of the compiled update
    (UTD 1: XLA counts a scan body once; no LayerNorm, whose elementwise work XLA counts and we do not).
    A count off by a layer, the UTD factor or the actor step would leave the band."""
    proc = subprocess.run([sys.executable, "-c", FLOPS_CHECK], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name, (ours, xla) in json.loads(proc.stdout.strip().splitlines()[-1]).items():
        assert 0.88 * xla <= ours <= xla, (name, ours, xla)


def test_pixel_update_reference_times_both_updates_without_recompiling():
    result = run_json("pixel_update_reference", "--batch-size", "4", "--rounds", "2")
    for name in ("ours", "reference"):
        assert result[f"{name}_s_median"] > 0 and result[f"{name}_compile_s"] > 0
    assert result["reference_over_ours"] > 0
    assert "ynn_fusion_type=individual_dot" in result["xla_flags"]  # the learner's own CPU flags, for both


def test_polyak_q_bound_curve_is_what_our_critic_reaches_and_does_not_beat():
    """benchmarks/analysis/polyak_q_bound.py reads 'observed / limited ~ 1' as 'the critic learns the values as fast as the
    target network lets it'. Check that reading on our real update: constant reward 1, no terminals, no entropy
    backup, the paper's tau 0.005 (gamma 0.9 so the level, 10, is reached in a test's budget) and a critic lr fast
    enough to fit each target. The mean Q must stay under r + gamma Q'(n) and come within 12 % of it by 1,000
    updates (it trails by the few dozen updates the critic needs to fit r itself)."""
    from benchmarks.analysis.polyak_q_bound import polyak_curve
    from rlpd_cli.agents import create_agent, update
    from rlpd_cli.agents.config import AgentConfig

    config = AgentConfig(ensemble_size=2, num_min_qs=1, utd=25, num_layers=2, hidden_dim=16, batch_size=16,
                         tau=0.005, discount=0.9, backup_entropy=False, critic_lr=3e-3)
    obs_dim, act_dim, u, b = 3, 2, config.utd, config.batch_size
    agent, rng, ratios = create_agent(config, obs_dim, act_dim, seed=0), np.random.default_rng(0), []
    for call in range(1, 41):
        batch = {"observations": rng.normal(size=(u, b, obs_dim)).astype(np.float32),
                 "actions": rng.uniform(-1, 1, size=(u, b, act_dim)).astype(np.float32),
                 "rewards": np.ones((u, b), np.float32), "masks": np.ones((u, b), np.float32),
                 "next_observations": rng.normal(size=(u, b, obs_dim)).astype(np.float32)}
        agent, metrics = update(agent, batch)
        limit = 1 + config.discount * polyak_curve(np.array(call * u), 1.0, config.discount, config.tau)
        ratios.append(float(metrics["q_mean"]) / float(limit))
    assert max(ratios) <= 1.02, ratios
    assert ratios[-1] >= 0.88, ratios


def test_pixel_seeds_merges_run_dirs_over_the_record_and_uses_the_reports_estimators(tmp_path):
    """benchmarks/analysis/pixel_seeds.py: a run dir's evaluations replace the record's rows of its variant and seed once it
    has evaluated as far (a shorter rerun leaves them; new seeds are added), runs are counted as `rlpd report`
    counts them (in-progress in; diverged runs and other tasks out), and the table's IQM / P(RLPD > Online) are
    rlpd_cli.report.stats' on those scores."""
    import pandas as pd

    from benchmarks.analysis.pixel_seeds import COLUMNS, merge, run_rows, table
    from rlpd_cli.report.stats import bootstrap_ci, poi_ci
    from tests.runs_util import write_run

    record = pd.DataFrame([("rlpd", 0, 1000, 10.0, "old", "d"), ("rlpd", 1, 1000, 20.0, "old", "d"),
                           ("online", 0, 1000, 1.0, "old", "d"), ("online", 1, 1000, 99.0, "old", "d")],
                          columns=COLUMNS)
    task = "dmc-cartpole-swingup-expert-gen"
    write_run(tmp_path, "pixels", task, "online", 1, [0, 1000], [3.0, 2.0])
    write_run(tmp_path, "pixels", task, "rlpd", 0, [0], [9.0], state="running")  # not as far as the record: ignored
    write_run(tmp_path, "pixels", task, "rlpd", 2, [0, 1000], [4.0, 30.0], state="running")  # in progress: counts
    write_run(tmp_path, "pixels", task, "rlpd", 3, [0, 1000], [5.0, 77.0], state="diverged")  # the report drops it
    write_run(tmp_path, "pixels", "dmc-cartpole-swingup-medium-gen", "rlpd", 4, [0, 1000], [6.0, 88.0])  # other task
    write_run(tmp_path, "pixels-baselines", task, "drqv2", 0, [0, 1000], [1.0, 15.0])  # the other suite's root
    write_run(tmp_path, "pixels-baselines", task, "drqv2", 1, [0, 1000], [2.0, 25.0])
    scores = merge(record, run_rows([tmp_path], "here"))
    at = scores[scores["step"] == 1000]
    assert at[(at["variant"] == "online") & (at["seed"] == 1)]["score"].tolist() == [2.0]  # the run dir wins
    assert sorted(at[at["variant"] == "rlpd"]["score"]) == [10.0, 20.0, 30.0]
    assert (scores["step"] == 0).sum() == 4 and set(scores["seed"]) == {0, 1, 2}
    assert set(scores.loc[scores["machine"] == "here", "date"]) == {dt.datetime.now(dt.UTC).date().isoformat()}
    (row,) = table(scores, reps=200)
    rlpd, online = np.array([10.0, 20.0, 30.0]), np.array([1.0, 2.0])
    assert row["rlpd"]["iqm"] == bootstrap_ci([rlpd], reps=200)
    assert row["p_rlpd_gt_online"] == poi_ci([rlpd], [online], reps=200)
    assert row["p_rlpd_gt_online"].point == 1.0
    drqv2 = np.array([15.0, 25.0])
    assert row["drqv2"]["iqm"] == bootstrap_ci([drqv2], reps=200)
    assert row["p_rlpd_gt_drqv2"] == poi_ci([rlpd], [drqv2], reps=200)
    assert 0.0 < row["p_rlpd_gt_drqv2"].point < 1.0


def test_seed_curves_tables_every_seed_and_the_reports_iqm(tmp_path, capsys):
    """benchmarks/analysis/seed_curves.py: per seed the value at the chosen steps and its best with the step; per variant
    and step the IQM with the report's CI; diverged runs left out as the report leaves them; one task only."""
    from benchmarks.analysis import seed_curves
    from rlpd_cli.report.stats import bootstrap_ci
    from tests.runs_util import write_run

    for seed, scores in enumerate([[0, 90, 10], [0, 20, 30], [5, 40, 80]]):
        write_run(tmp_path, "s", "hopper", "sac", seed, [0, 1000, 2000], scores)
    write_run(tmp_path, "s", "hopper", "sac", 3, [0, 1000, 2000], [0, 99, 99], state="diverged")
    evals = seed_curves.load([tmp_path], None, "episode_return")  # write_run: return = 10 x score
    seeds = seed_curves.per_seed(evals, [1000, 2000])
    assert seeds["seed"].tolist() == [0, 1, 2]
    assert seeds["@2,000"].tolist() == [100.0, 300.0, 800.0]
    assert list(zip(seeds["best"], seeds["best step"], strict=True)) == [(900.0, 1000), (300.0, 2000), (800.0, 2000)]
    agg = seed_curves.aggregate(evals, [2000])
    ci = bootstrap_ci([np.array([100.0, 300.0, 800.0])], "iqm")
    assert agg["IQM"].tolist() == [ci.point] and agg["IQM 95% CI"].tolist() == [f"[{ci.lo:.0f}, {ci.hi:.0f}]"]
    write_run(tmp_path, "s", "walker", "sac", 0, [0], [1.0])
    with pytest.raises(SystemExit, match="several tasks"):
        seed_curves.load([tmp_path], None, "score")
    assert len(seed_curves.load([tmp_path], "walker", "score")) == 1


def test_utd_wall_time_costs_a_utd_by_its_fastest_run_made_in_one_piece(tmp_path):
    """benchmarks/analysis/utd_wall_time.py (docs/results/locomotion.md): a resumed run's clock includes its first piece's load, so
    it is printed but not used; a UTD's cost is its fastest one-piece run (a loaded machine only slows runs)."""
    import pandas as pd

    from benchmarks.analysis import utd_wall_time as utd_budget
    from tests.runs_util import write_run

    for seed, (wall, since_start) in enumerate([(500.0, 500.0), (200.0, 100.0), (450.0, 450.0)]):
        run = write_run(tmp_path, utd_budget.SUITE, utd_budget.TASK, "utd=20", seed, [0, 10_000], [0.0, 50.0])
        evals = pd.read_csv(run.path / "eval.csv").assign(wall_time_s=[1.0, wall])
        evals.to_csv(run.path / "eval.csv", index=False)
        status = json.loads((run.path / "status.json").read_text())
        status.update(started_at=1e9, finished_at=1e9 + since_start, wall_time_s=wall)
        (run.path / "status.json").write_text(json.dumps(status))
    runs = utd_budget.curves(tmp_path, "utd=20")
    assert [d.attrs["one_piece"] for d in runs] == [True, False, True]
    assert utd_budget.cost_per_10k(runs) == (450.0, [500.0, 200.0, 450.0])
    assert utd_budget.cost_per_10k(runs[1:2]) == (200.0, [200.0])  # nothing in one piece: the fastest of all
    write_run(tmp_path, utd_budget.SUITE, utd_budget.TASK, "utd=20", 3, [0, 5_000], [0.0, 9.0], state="running")
    assert len(utd_budget.curves(tmp_path, "utd=20")) == 3  # a run not finished is left out


def test_pytest_time_reads_durations_and_the_outcome_line_as_pytest_prints_them():
    from benchmarks.speed.pytest_time import parse_pytest

    output = "\n".join([
        "........s.F",
        "============================== slowest durations ===============================",
        "12.50s call     tests/test_a.py::test_one[x]",
        "2.00s setup    tests/test_a.py::test_one[x]",
        "0.25s teardown tests/test_a.py::test_one[x]",
        "3.00s call     tests/test_b.py::test_two",
        "(5 durations < 0.005s hidden.  Use -vv to show these durations.)",
        "1 failed, 9 passed, 1 skipped, 2 deselected in 20.53s (0:00:20)",
    ])
    parsed = parse_pytest(output)
    assert parsed["tests"]["tests/test_a.py::test_one[x]"] == {"call": 12.5, "setup": 2.0, "teardown": 0.25}
    assert parsed["files"] == {"tests/test_a.py": 14.75, "tests/test_b.py": 3.0}
    assert parsed["outcome"]["pytest_s"] == 20.53
    assert parsed["counts"] == {"failed": 1, "passed": 9, "skipped": 1, "deselected": 2}
    # the decorated form pytest prints without -q
    assert parse_pytest("===== 610 passed, 1 skipped in 1028.12s (0:17:08) =====")["outcome"]["pytest_s"] == 1028.12


@pytest.mark.parametrize(("option", "candidate"), [(["--peeled"], "peeled last critic step"),
                                                   (["--unroll", "2"], "scan unrolled 2")])
def test_update_ab_checks_a_candidate_gives_the_same_parameters_then_times_both(option, candidate):
    proc = subprocess.run([sys.executable, "-m", "benchmarks.speed.update_ab", *option, "--sizes", "tiny",
                           "--rounds", "2", "--calls", "1", "--json"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    record = json.loads(proc.stdout.strip().splitlines()[-1])
    assert record["candidate"] == candidate
    (row,) = record["sizes"]
    assert row["size"] == "tiny" and row["metric_keys_equal"]
    assert row["max_abs_param_diff"] <= 1e-6 and row["max_abs_metric_diff"] <= 1e-5  # the same update
    assert row["old_s_per_env_step"] > 0 and row["new_s_per_env_step"] > 0 and row["speedup_old_over_new"] > 0
