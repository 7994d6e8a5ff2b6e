"""`rlpd report`: estimators against hand computations, run dirs -> summary values, figures, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console
from scipy.stats import mannwhitneyu, trim_mean

from rlpd_cli import specs
from rlpd_cli.errors import RlpdError
from rlpd_cli.report import build_report, curves, stats
from rlpd_cli.report.collect import collect, domain_of
from rlpd_cli.report.plots import DPI, REFERENCE_COLOR, SINGLE, line_width, variant_styles
from rlpd_cli.report.tables import tex_escape
from tests.runs_util import write_run

STEPS = [0, 10_000, 20_000, 30_000, 40_000]


# -- estimators ------------------------------------------------------------------------------------------

def test_iqm_is_the_25_percent_trimmed_mean_of_pooled_runs() -> None:
    assert stats.iqm([np.array([1.0, 2, 3, 4]), np.array([5.0, 6, 7, 8])]) == pytest.approx(4.5)  # mean(3,4,5,6)
    x = np.array([0.0, 0, 1, 50, 60, 70, 100, 1000])
    assert stats.iqm([x]) == pytest.approx(np.mean([1, 50, 60, 70]))


def test_iqm_equals_scipy_trim_mean_for_every_number_of_runs() -> None:
    rng = np.random.default_rng(2)
    for n in range(1, 30):
        x = rng.integers(0, 11, size=(40, n)).astype(float) * 10   # ties, as in 10-episode success scores
        np.testing.assert_array_equal(stats.ESTIMATORS["iqm"](x), trim_mean(x, 0.25, axis=-1))


def test_optimality_gap_counts_only_shortfall_below_100() -> None:
    assert stats.optimality_gap([np.array([50.0, 100.0, 120.0])]) == pytest.approx(50 / 3)


def test_probability_of_improvement_counts_ties_as_half() -> None:
    x, y = np.array([1.0, 2, 3]), np.array([2.0, 2])
    assert stats.probability_of_improvement([x], [y]) == pytest.approx(0.5)  # (0+0+.5+.5+1+1)/6
    assert stats.probability_of_improvement([x, np.array([3.0, 4])], [y, np.array([1.0, 2])]) == pytest.approx(0.75)
    rng = np.random.default_rng(3)
    a, b = rng.integers(0, 5, 7).astype(float), rng.integers(0, 5, 9).astype(float)
    u = mannwhitneyu(a, b).statistic
    assert stats.probability_of_improvement([a], [b]) == pytest.approx(u / (a.size * b.size))


def test_bootstrap_ci_of_two_values_is_exact() -> None:
    # Resampled means of [0, 10] are 0, 5, 10 with prob. 1/4, 1/2, 1/4: the 95 % interval is [0, 10].
    ci = stats.bootstrap_ci([np.array([0.0, 10.0])], "mean", reps=4000)
    assert (ci.point, ci.lo, ci.hi) == (5.0, 0.0, 10.0)


def test_bootstrap_is_stratified_within_tasks() -> None:
    # Each task is constant, so a stratified resample always holds two 0s and two 100s: a zero-width CI.
    # Pooled (unstratified) resampling would give a wide one.
    ci = stats.bootstrap_ci([np.array([0.0, 0.0]), np.array([100.0, 100.0])], "mean")
    assert (ci.lo, ci.hi) == (50.0, 50.0)


def _brute_force_ci(per_task: list[np.ndarray], fn, reps: int, seed: int) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    dist = []
    for _ in range(reps):
        sample = np.concatenate([[x[rng.integers(len(x))] for _ in range(len(x))] for x in per_task])
        dist.append(fn(sample))
    return float(np.percentile(dist, 2.5)), float(np.percentile(dist, 97.5))


def test_iqm_ci_agrees_with_a_brute_force_bootstrap() -> None:
    rng = np.random.default_rng(0)
    tasks = [rng.normal(60, 15, 10), rng.normal(30, 5, 6)]
    ci = stats.bootstrap_ci(tasks, "iqm", reps=4000, seed=1)
    lo, hi = _brute_force_ci(tasks, lambda s: trim_mean(s, 0.25), reps=4000, seed=99)
    width = hi - lo
    assert ci.lo == pytest.approx(lo, abs=0.08 * width)
    assert ci.hi == pytest.approx(hi, abs=0.08 * width)
    assert ci.lo < ci.point < ci.hi


def test_single_run_has_no_ci() -> None:
    ci = stats.bootstrap_ci([np.array([42.0])])
    assert ci.point == 42.0 and not ci.has_ci


def test_performance_profile_is_task_averaged_fraction_above_tau() -> None:
    prof, lo, hi = stats.performance_profile([np.array([10.0, 50.0, 90.0])], np.array([0.0, 50.0, 100.0]))
    np.testing.assert_allclose(prof, [1.0, 1 / 3, 0.0])
    assert np.all(lo <= prof) and np.all(prof <= hi)
    prof, _, _ = stats.performance_profile([np.array([10.0]), np.array([50.0, 90.0])], np.array([20.0]))
    np.testing.assert_allclose(prof, [0.5])


# -- curves --------------------------------------------------------------------------------------------

def test_seeds_on_different_grids_are_interpolated_never_extrapolated() -> None:
    fine = (np.array([0.0, 10, 20, 30, 40]), np.array([0.0, 10, 20, 30, 40]))
    coarse = (np.array([0.0, 20]), np.array([0.0, 40]))
    c = curves.task_curve([fine, coarse])
    np.testing.assert_array_equal(c.steps, [0, 10, 20, 30, 40])
    np.testing.assert_allclose(c.mean, [0, 15, 30, 30, 40])   # coarse seed: 20 at 10k (interpolated), none after 20k
    np.testing.assert_array_equal(c.count, [2, 2, 2, 1, 1])
    assert curves.first_step_reaching(c, 30) == 20
    assert np.isnan(curves.value_at(coarse, 30))


def test_domain_curve_averages_tasks_per_seed() -> None:
    a = {0: (np.array([0.0, 10]), np.array([0.0, 100])), 1: (np.array([0.0, 10]), np.array([0.0, 50]))}
    b = {0: (np.array([0.0, 10]), np.array([0.0, 0])), 1: (np.array([0.0, 10]), np.array([0.0, 50]))}
    c = curves.domain_curve({"a": a, "b": b})
    np.testing.assert_allclose(c.mean, [0, 50])     # seed 0: (100+0)/2, seed 1: (50+50)/2
    np.testing.assert_allclose(c.std, [0, 0])


def test_curve_band_is_the_bootstrap_ci_of_the_mean_and_stays_within_the_seeds_range() -> None:
    # Two seeds at 0 and 100: mean ± 1 std would run from -21 to 121 on a score bounded by 0 and 100; the
    # resampled means are 0, 50 and 100, so the 95 % band is the seeds' min-max range, [0, 100].
    two = [(np.array([0.0, 10]), np.array([0.0, 0])), (np.array([0.0, 10]), np.array([0.0, 100]))]
    c = curves.task_curve(two, band=True)
    np.testing.assert_allclose(c.mean, [0, 50])
    assert c.mean[1] - c.std[1] < 0 and c.mean[1] + c.std[1] > 100
    np.testing.assert_allclose(c.lo, [0, 0])
    np.testing.assert_allclose(c.hi, [0, 100])
    # Ten seeds: the band holds the mean, lies inside [min, max], and is narrower than that range.
    rng = np.random.default_rng(0)
    ten = [(np.array([0.0, 10]), np.array([0.0, float(v)])) for v in rng.choice([0.0, 100.0], 10)]
    c = curves.task_curve(ten, band=True)
    finals = np.array([r[1][1] for r in ten])
    assert finals.min() <= c.lo[1] < c.mean[1] < c.hi[1] <= finals.max()
    assert c.hi[1] - c.lo[1] < finals.max() - finals.min()
    # One seed, or a step only one seed reached: no band there (nothing to resample).
    assert np.isnan(curves.task_curve(two[:1], band=True).lo).all()
    assert curves.task_curve(two).lo is None  # the summary's curves skip the bootstrap


def test_coinciding_variants_differ_in_dash_marker_and_width() -> None:
    styles = variant_styles(["online", "rlpd", "sacfd", "bc"], "rlpd")
    drawn = sorted(styles.values(), key=lambda st: st.rank)
    assert [st.rank for st in drawn] == [0, 1, 2, 3] and styles["rlpd"].rank == 0
    assert len({(st.linestyle, st.marker) for st in drawn}) == 4
    widths = [line_width(st) for st in drawn]
    assert widths == sorted(widths, reverse=True) and len(set(widths)) == 4  # each drawn narrower on top


def _quickstart_like(root: Path) -> None:
    """RLPD solving, online and sacfd both at 0 all along (the quickstart's picture), 2 seeds."""
    steps = list(range(0, 8001, 500))
    rlpd = {0: [0] * 6 + [20, 90, 100, 90, 20] + [100] * 6, 1: [0] * 6 + [40, 70, 100, 100, 30, 0] + [100] * 5}
    for seed in (0, 1):
        write_run(root, "quickstart", "pointmaze-medium", "rlpd", seed, steps, rlpd[seed])
        write_run(root, "quickstart", "pointmaze-medium", "online", seed, steps, [0.0] * len(steps))
        write_run(root, "quickstart", "pointmaze-medium", "sacfd", seed, steps, [0.0] * len(steps))


def _pixels_near(image: np.ndarray, hex_color: str, tol: int = 40) -> int:
    rgb = np.array([int(hex_color[i:i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(image[..., :3].astype(int) - rgb).max(axis=-1) <= tol).sum())


def test_curves_show_every_variant_where_lines_coincide_in_a_figure_sized_to_its_panel(tmp_path: Path) -> None:
    from PIL import Image

    _quickstart_like(tmp_path)
    result = build_report(tmp_path, formats=("png",))
    png = next(f for f in result.files if f.name == "curves_tasks.png")
    image = np.asarray(Image.open(png).convert("RGB"))
    styles = variant_styles(["rlpd", "online", "sacfd"], "rlpd")
    # online is drawn under sacfd on the same zero line: both colors must still be on the canvas, plenty of it
    for v in ("online", "sacfd"):
        assert _pixels_near(image, styles[v].color) > 500, v
    height, width = image.shape[:2]
    # a one-panel figure: the title and the legend's note wrap to its width instead of widening the canvas
    assert width <= (SINGLE[0] + 0.6) * DPI and height <= (SINGLE[1] + 1.6) * DPI, (width, height)


def test_domain_from_run_json_or_task_name() -> None:
    assert domain_of("antmaze-large-diverse-v2", {}) == "antmaze"
    assert domain_of("relocate-binary-v0", {}) == "adroit"
    assert domain_of("walker2d-medium-v2", {}) == "locomotion"
    assert domain_of("pointmaze-umaze", {}) == "pointmaze"
    assert domain_of("my-task", {"task": {"domain": "robots"}}) == "robots"
    assert domain_of("my-task", {"agent": {"preset": "adroit"}}) == "adroit"


# -- run dirs -> summary ---------------------------------------------------------------------------------

def _scores(final: float) -> list[float]:
    return [final * s / STEPS[-1] for s in STEPS]


@pytest.fixture(scope="module")
def suite_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """pointmaze: rlpd 4 seeds (finals 10..40), layernorm=off 4 seeds (15..45, one still running);
    antmaze: rlpd one seed, layernorm=off one diverged + one fine; plus a corrupt eval.csv and run.json."""
    root = tmp_path_factory.mktemp("results")
    for seed, final in enumerate([10.0, 20.0, 30.0, 40.0]):
        write_run(root, "abl", "pointmaze-umaze", "rlpd", seed, STEPS, _scores(final),
                  q_max=[1 + s / 100 for s in STEPS])
    for seed, final in enumerate([15.0, 25.0, 35.0]):
        write_run(root, "abl", "pointmaze-umaze", "layernorm=off", seed, STEPS, _scores(final),
                  factors={"layernorm": "off"}, q_max=[1 + s for s in STEPS])
    write_run(root, "abl", "pointmaze-umaze", "layernorm=off", 3, STEPS[:3], [0.0, 20.0, 45.0], state="running",
              factors={"layernorm": "off"})
    write_run(root, "abl", "antmaze-umaze-v2", "rlpd", 0, STEPS, _scores(60.0))
    write_run(root, "abl", "antmaze-umaze-v2", "layernorm=off", 0, STEPS[:2], [0.0, 1.0], state="diverged",
              factors={"layernorm": "off"}, q_max=[1.0, 1e9])
    write_run(root, "abl", "antmaze-umaze-v2", "layernorm=off", 1, STEPS, _scores(50.0), factors={"layernorm": "off"})
    bad_csv = write_run(root, "abl", "pointmaze-umaze", "rlpd", 8, STEPS, _scores(99.0))
    (bad_csv.path / "eval.csv").write_bytes(b"\x00\xff garbage\n1,2,3,4,5,6,7,8,9,10\n")
    bad_json = write_run(root, "abl", "pointmaze-umaze", "rlpd", 9, STEPS, _scores(99.0))
    (bad_json.path / "run.json").write_text("{not json")
    return root


@pytest.fixture(scope="module")
def report(suite_dir: Path, tmp_path_factory: pytest.TempPathFactory):
    console = Console(record=True, width=200)
    result = build_report(suite_dir, out=tmp_path_factory.mktemp("report"), formats=("png", "svg"),
                          console=console)
    return result, console.export_text()


def _row(result, task: str, variant: str):
    s = result.summary
    rows = s[(s["task"] == task) & (s["variant"] == variant)]
    assert len(rows) == 1
    return rows.iloc[0]


def test_summary_has_exact_mean_std_and_iqm(report) -> None:
    result, _ = report
    row = _row(result, "pointmaze-umaze", "rlpd")
    assert row["n"] == 4
    assert row["final_mean"] == pytest.approx(25.0)
    assert row["final_std"] == pytest.approx(np.std([10, 20, 30, 40], ddof=1))
    assert row["iqm"] == pytest.approx(25.0)     # trim_mean([10,20,30,40], .25) = mean(20, 30)
    lo, hi = _brute_force_ci([np.array([10.0, 20, 30, 40])], lambda s: trim_mean(s, 0.25), 3000, 5)
    assert row["iqm_lo"] == pytest.approx(lo, abs=2.5) and row["iqm_hi"] == pytest.approx(hi, abs=2.5)


def test_summary_probability_of_improvement_over_reference(report) -> None:
    result, _ = report
    row = _row(result, "pointmaze-umaze", "layernorm=off")
    finals = np.array([15.0, 25, 35, 45])   # the running seed's latest evaluation is 45
    ref = np.array([10.0, 20, 30, 40])
    expected = np.mean([(x > y) + 0.5 * (x == y) for x in finals for y in ref])
    assert row["poi"] == pytest.approx(expected)
    assert row["poi_lo"] <= row["poi"] <= row["poi_hi"]
    assert np.isnan(_row(result, "pointmaze-umaze", "rlpd")["poi"])


def test_budgets_and_steps_to_threshold(report) -> None:
    result, _ = report
    row = _row(result, "pointmaze-umaze", "rlpd")
    assert row["budget_step"] == 40_000             # the running seed (at 20k) does not shrink the budget
    assert row["score_at_50"] == pytest.approx(12.5)
    assert row["score_at_100"] == pytest.approx(25.0)
    off = _row(result, "pointmaze-umaze", "layernorm=off")
    assert off["score_at_100"] == pytest.approx(25.0)   # running seed has no value at 40k: not extrapolated
    assert np.isnan(row["steps_to_50"])
    assert _row(result, "antmaze-umaze-v2", "rlpd")["steps_to_50"] == 40_000
    # IQM [95 % CI] at 50 % of the budget (20k): seeds at 5, 10, 15, 20 -> mean(10, 15)
    assert row["iqm_at_50"] == pytest.approx(12.5) and row["iqm_at_50_lo"] <= 12.5 <= row["iqm_at_50_hi"]
    assert off["iqm_at_50"] == pytest.approx(15.0)  # 7.5, 12.5, 17.5 and the running seed's 45 -> mean(12.5, 17.5)
    every = result.summary[(result.summary["scope"] == "all") & (result.summary["variant"] == "rlpd")].iloc[0]
    assert every["iqm_at_50"] == pytest.approx(trim_mean([5.0, 10, 15, 20, 30], 0.25))  # both tasks' seeds, pooled
    assert np.isnan(_row(result, "antmaze-umaze-v2", "rlpd")["iqm_at_50_lo"])  # one seed: no CI


def test_in_progress_runs_are_included_and_marked(report) -> None:
    result, console = report
    row = _row(result, "pointmaze-umaze", "layernorm=off")
    assert (row["n"], row["running"]) == (4, 1)
    assert "4 (1 running)" in console


def test_diverged_runs_are_excluded_and_counted(report) -> None:
    result, _ = report
    row = _row(result, "antmaze-umaze-v2", "layernorm=off")
    assert (row["n"], row["excluded"]) == (1, 1)
    assert row["final_mean"] == pytest.approx(50.0)
    assert any("diverged" in w and "antmaze-umaze-v2/layernorm=off/seed_0" in w for w in result.warnings)


def test_rising_curves_have_no_fall_and_a_last3_below_the_final(report) -> None:
    result, console = report
    row = _row(result, "pointmaze-umaze", "rlpd")
    assert (row["n_online"], row["n_fell_back"], row["fell_back"], row["final_minus_best"]) == (4, 0, 0.0, 0.0)
    # ramps to 10..40: the last three evaluations are at 20k, 30k, 40k, so last-3 = final * (.5 + .75 + 1) / 3
    assert row["last3_iqm"] == pytest.approx(np.mean([20 * 0.75, 30 * 0.75]))
    assert "0 of 4: 0.00 [0.00, 0.00]" in (result.out / "summary.md").read_text()
    assert "0 of 4: 0.00 [0.00, 0.00]" in console


def test_one_seed_says_no_ci(report) -> None:
    result, console = report
    row = _row(result, "antmaze-umaze-v2", "rlpd")
    assert row["n"] == 1 and np.isnan(row["iqm_lo"])
    assert "n=1, no CI" in console
    assert "n=1, no CI" in (result.out / "summary.md").read_text()


def test_corrupt_files_are_named_and_skipped(report) -> None:
    result, _ = report
    text = "\n".join(result.warnings)
    assert "seed_8" in text and "eval.csv" in text
    assert "seed_9" in text and "run.json" in text
    assert 99.0 not in set(result.data["score"])


def test_factors_are_discovered_and_baseline_level_inferred(report) -> None:
    result, _ = report
    assert result.factors == ["layernorm"]
    levels = result.data.groupby("variant")["layernorm"].unique().to_dict()
    assert list(levels["layernorm=off"]) == ["off"]
    assert list(levels["rlpd"]) == ["on"]              # from critic_layer_norm: true in its run.json


def test_aggregate_rows_pool_tasks(report) -> None:
    result, _ = report
    row = _row(result, "all tasks", "rlpd")
    assert (row["scope"], row["n"], row["n_tasks"]) == ("all", 5, 2)
    # seed 0 averages pointmaze 10 and antmaze 60; seeds 1-3 have pointmaze only.
    assert row["final_mean"] == pytest.approx(np.mean([35, 20, 30, 40]))
    assert row["iqm"] == pytest.approx(trim_mean([10, 20, 30, 40, 60], 0.25))


def test_every_figure_and_table_is_written(report) -> None:
    result, console = report
    names = {p.name for p in result.files}
    for stem in ("curves_tasks", "curves_domains", "ablation_layernorm", "aggregate_intervals",
                 "performance_profiles", "probability_of_improvement", "q_values"):
        assert {f"{stem}.png", f"{stem}.svg"} <= names, stem
    assert {"summary.csv", "summary.md", "summary.tex", "data.csv"} <= names
    for path in result.files:
        assert path.exists() and path.stat().st_size > 0, path
        assert path.name in console
    assert (result.out / "curves_tasks.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_latex_escapes_underscores_and_uses_booktabs(tmp_path: Path) -> None:
    for seed in range(2):
        write_run(tmp_path, "s", "pen_binary", "weight_decay", seed, STEPS, _scores(10.0 + seed))
    result = build_report(tmp_path, formats=("png",), reference="weight_decay")
    tex = (result.out / "summary.tex").read_text()
    assert r"pen\_binary" in tex and r"weight\_decay" in tex and "pen_binary" not in tex
    assert r"\toprule" in tex and r"\bottomrule" in tex
    assert tex_escape("a_b & 50% #1") == r"a\_b \& 50\% \#1"


def test_several_configs_keep_the_most_recent(tmp_path: Path) -> None:
    write_run(tmp_path, "s", "pointmaze-umaze", "rlpd", 0, STEPS, _scores(10.0))
    old = write_run(tmp_path, "s", "pointmaze-umaze", "rlpd", 0, STEPS, _scores(90.0),
                    agent=specs.AgentConfig(utd=5))
    status = json.loads((old.path / "status.json").read_text())
    (old.path / "status.json").write_text(json.dumps({**status, "updated_at": 1.0}))
    col = collect(tmp_path)
    assert set(col.evals["score"].round(6)) == set(np.round(_scores(10.0), 6))
    assert any("2 configs" in w and "left out" in w for w in col.warnings)


def test_missing_reference_skips_poi_with_a_warning(tmp_path: Path) -> None:
    write_run(tmp_path, "s", "pointmaze-umaze", "sac", 0, STEPS, _scores(10.0))
    result = build_report(tmp_path, formats=("png",))
    assert any("reference variant 'rlpd'" in w for w in result.warnings)
    assert result.summary["poi"].isna().all()


def test_variant_colors_are_fixed_and_reference_is_black() -> None:
    a = variant_styles(["b", "rlpd", "a"], "rlpd")
    b = variant_styles(["a", "b", "rlpd"], "rlpd")
    assert a == b and a["rlpd"].color == REFERENCE_COLOR
    assert len({s.color for s in a.values()}) == 3


# -- bad input -----------------------------------------------------------------------------------------

def test_nonexistent_dir_is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(RlpdError) as err:
        build_report(tmp_path / "nope")
    assert "no such directory" in str(err.value) and "rlpd run" in str(err.value)


def test_dir_without_runs_is_one_clear_error(tmp_path: Path) -> None:
    (tmp_path / "something").mkdir()
    with pytest.raises(RlpdError, match="no run directories"):
        build_report(tmp_path)


def test_unknown_format_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(RlpdError, match="format"):
        build_report(tmp_path, formats=("png", "gif"))


def test_runs_without_evaluations_give_a_report_of_counts(tmp_path: Path) -> None:
    spec = specs.RunSpec(suite="s", task=specs.TaskEntry(name="pointmaze-umaze"), variant="rlpd", seed=0,
                         agent=specs.AgentConfig(), budget=specs.Budget())
    from rlpd_cli.results import RunDir, run_dir_for
    run = RunDir(run_dir_for(tmp_path, spec))
    run.write_spec(spec)
    run.update_status(state="running", step=0)
    result = build_report(tmp_path, formats=("png",))
    assert result.summary.empty
    assert any("not evaluated yet" in w for w in result.warnings)
    assert (result.out / "summary.md").exists()


def test_resources_table_reports_wall_time_speed_and_memory(tmp_path: Path) -> None:
    for seed, (wall, rss) in enumerate([(100.0, 700.0), (300.0, 900.0)]):
        run = write_run(tmp_path, "s", "pointmaze-umaze", "rlpd", seed, STEPS, [0, 10, 20, 30, 40])
        run.update_status(wall_time_s=wall, peak_rss_mb=rss)
    result = build_report(tmp_path)
    table = (result.out / "resources.csv").read_text().splitlines()
    assert table[0].split(",")[:4] == ["task", "variant", "runs", "done"]
    row = dict(zip(table[0].split(","), table[1].split(","), strict=True))
    assert row["runs"] == "2" and float(row["wall_time_s_mean"]) == 200.0 and float(row["peak_rss_mb_max"]) == 900.0
    # 40,000 steps in 100 s and in 300 s: mean of 400 and 133.3 steps/s
    assert abs(float(row["env_steps_per_s_mean"]) - (400 + 40_000 / 300) / 2) < 1e-3
    assert "| pointmaze-umaze | rlpd | 2 | 40,000 | 200 s / 300 s |" in (result.out / "resources.md").read_text()


def test_seeds_still_pretraining_give_no_score_at_an_online_step_and_no_warning(tmp_path) -> None:
    """Cal-QL / WSRL seeds evaluated only at negative (pre-training) steps so far: the budget columns are
    empty for them, and the user's terminal shows no numpy RuntimeWarning."""
    import warnings

    for seed in range(2):
        write_run(tmp_path, "s", "pointmaze-umaze", "rlpd", seed, [0, 1000, 2000], [0.0, 50.0, 100.0],
                  budget_steps=2000)
        write_run(tmp_path, "s", "pointmaze-umaze", "wsrl", seed, [-2000, -1000], [10.0, 30.0], state="running",
                  budget_steps=2000, pretrain_steps=2000)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        result = build_report(tmp_path, out=tmp_path / "report", formats=("png",), console=Console(record=True))
    row = _row(result, "pointmaze-umaze", "wsrl")
    assert np.isnan(row["score_at_50"]) and np.isnan(row["iqm_at_50"])
    assert _row(result, "pointmaze-umaze", "rlpd")["iqm_at_50"] == pytest.approx(50.0)


def test_the_verdict_every_launcher_prints_does_not_import_matplotlib():
    # rlpd run prints report.verdict's lines; the plotting module (and matplotlib, ~0.5 s) loads only to draw
    code = ("import sys, rlpd_cli.runner, rlpd_cli.report.verdict, rlpd_cli.report; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib' or m == 'rlpd_cli.report.plots'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
