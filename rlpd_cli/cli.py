"""The `rlpd` command line. Commands parse, call the library, and render; nothing else lives here."""

from __future__ import annotations

import os
import shlex
import signal
import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from rlpd_cli.errors import RlpdError, SuiteError
from rlpd_cli.output import cell_text, check_format, emit, show, to_json

EXIT_CODES = ("Exit codes: 0 success; 1 an error of ours or a run that did not finish (failed / diverged; see "
              "`rlpd status`); 2 a bad suite, --set, task name or command line; 130 interrupted (Ctrl-C: rerun "
              "the same command to resume).")
app = typer.Typer(help="RLPD experiment runner: suites of tasks x seeds x variants, run dirs, reports.",
                  epilog=EXIT_CODES + " Shell completion: rlpd --install-completion.",
                  no_args_is_help=True, add_completion=True, pretty_exceptions_enable=False)
data_app = typer.Typer(help="Offline datasets: list, download, import, generate.", no_args_is_help=True)
app.add_typer(data_app, name="data")
console = Console(soft_wrap=True)  # text lines (paths, commands) are never wrapped; tables go through show()
err_console = Console(stderr=True, soft_wrap=True)

EMBEDDED_SUITES = Path(__file__).resolve().parent.parent / "suites"
QUICKSTART = EMBEDDED_SUITES / "quickstart.yaml"
_debug = {"on": False}


def _version(value: bool) -> None:
    if value:
        from rlpd_cli import __version__

        typer.echo(f"rlpd {__version__}")
        raise typer.Exit()


@app.callback()
def _root(debug: Annotated[bool, typer.Option("--debug", help="Show Python tracebacks for errors.")] = False,
          version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                                help="Print the version and exit.")] = False):
    _debug["on"] = debug


# -- shell completion (typer): suite files, task and factor names ------------------------------------------
def _complete_suites(incomplete: str) -> list[str]:
    """YAML files in the directory being typed (and in ./suites), then the embedded suites."""
    typed = Path(incomplete).parent if "/" in incomplete else Path()
    found = [p for d in dict.fromkeys([typed, typed / "suites"]) if d.is_dir() for p in sorted(d.iterdir())
             if p.suffix in (".yaml", ".yml")]
    names = [str(p) for p in found] + [str(p) for p in sorted(EMBEDDED_SUITES.glob("*.yaml"))]
    return [n for n in dict.fromkeys(names) if n.startswith(incomplete)]


def _complete_list(names: list[str], incomplete: str) -> list[str]:
    """Complete the last item of a comma-separated list."""
    head, _, last = incomplete.rpartition(",")
    prefix = f"{head}," if head else ""
    return [prefix + n for n in names if n.startswith(last)]


def _complete_tasks(incomplete: str) -> list[str]:
    from rlpd_cli.envs.registry import task_names

    return _complete_list(sorted(task_names()), incomplete)


def _complete_factors(incomplete: str) -> list[str]:
    from rlpd_cli.ablations import FACTORS

    return [n for n in FACTORS if n.startswith(incomplete)]


def _complete_trackers(incomplete: str) -> list[str]:
    from rlpd_cli.api import TRACKERS

    return _complete_list(list(TRACKERS), incomplete)


def _seeds(value: str | None) -> int | list[int] | None:
    from rlpd_cli.plan import parse_seeds

    return None if value is None else parse_seeds(value)


def _csv(value: str | None) -> list[str] | None:
    return [v.strip() for v in value.split(",") if v.strip()] if value else None


# -- options shared by `run` and `ablate` -----------------------------------------------------------------
SeedsOpt = Annotated[str | None, typer.Option(
    "--seeds", metavar="N|A-B|a,b", help="Seeds, overriding the suite's: a count N (0..N-1), a range A-B or a list "
    "a,b,c; --seeds 3-4 plans the same runs (same run ids) as the seed-3 and seed-4 runs of --seeds 5.")]
TasksOpt = Annotated[str | None, typer.Option("--tasks", help="Comma-separated subset of the suite's tasks.",
                                              autocompletion=_complete_tasks)]
WorkersOpt = Annotated[int | None, typer.Option("--workers", help="Concurrent runs (default: CPU count).")]
OutOpt = Annotated[Path, typer.Option("--out", help="Results root; runs land in OUT/<suite>/<task>/<variant>/.")]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="Override a field: --set agent.utd=5 "
                                                  "--set budget.steps=20000 (repeatable).")]
DryOpt = Annotated[bool, typer.Option("--dry-run", help="Print the planned runs and stop; writes nothing.")]
ForceOpt = Annotated[bool, typer.Option("--force", help="Rerun finished runs (their old results are deleted).")]
BackendOpt = Annotated[str | None, typer.Option("--backend", help="local | ray | slurm (default: the suite's).")]
RayOpt = Annotated[str | None, typer.Option("--ray-address", help="Ray cluster address (default: start local).")]
DownloadOpt = Annotated[bool, typer.Option("--download", help="Download missing Minari datasets first.")]
LogOpt = Annotated[str | None, typer.Option("--log", help="Experiment trackers, comma-separated: wandb,tensorboard "
                                            "(replaces the suite's logging.trackers; none = off). The CSVs stay "
                                            "the record; a failing tracker only warns.",
                                            autocompletion=_complete_trackers)]
VideoOpt = Annotated[bool, typer.Option("--video", help="Render one evaluation episode to RUN/videos/step_<n>.mp4 "
                                        "at every evaluation (= --set budget.video_every=1).")]
FormatOpt = Annotated[str, typer.Option("--format", help="table (never cuts names, also in a pipe), csv or json.")]
SuiteArg = Annotated[Path, typer.Argument(help="Suite YAML, e.g. suites/quickstart.yaml",
                                          autocompletion=_complete_suites)]


@app.command(epilog=EXIT_CODES)
def run(
    suite_file: SuiteArg,
    seeds: SeedsOpt = None,
    tasks: TasksOpt = None,
    variants: Annotated[str | None, typer.Option("--variants", help="Comma-separated subset of variants.")] = None,
    workers: WorkersOpt = None,
    out: OutOpt = Path("results"),
    set_: SetOpt = None,
    dry_run: DryOpt = False,
    force: ForceOpt = False,
    backend: BackendOpt = None,
    ray_address: RayOpt = None,
    download: DownloadOpt = False,
    log: LogOpt = None,
    video: VideoOpt = False,
) -> None:
    """Run a suite: every task x variant x seed, skipping runs that already finished."""
    from rlpd_cli import api

    suite = api.load_suite(suite_file, set_ or [], log=log, video=video)
    runs = api.plan(suite, out, seeds=_seeds(seeds), tasks=_csv(tasks), variants=_csv(variants))
    _execute(suite, runs, out, dry_run=dry_run, force=force, workers=workers, backend=backend,
             ray_address=ray_address, download=download)


@app.command(epilog=EXIT_CODES)
def ablate(
    factor: Annotated[list[str], typer.Option("--factor", help="Factor to ablate (repeat for a grid); "
                                              "see `rlpd factors`.", autocompletion=_complete_factors)],
    suite_file: Annotated[Path | None, typer.Option("--suite", help="Suite YAML (default: the quickstart).",
                                                    autocompletion=_complete_suites)] = None,
    levels: Annotated[list[str] | None, typer.Option("--levels", help="Levels, comma-separated; with several "
                                                     "factors: FACTOR=a,b (repeatable).")] = None,
    seeds: SeedsOpt = None,
    tasks: TasksOpt = None,
    workers: WorkersOpt = None,
    out: OutOpt = Path("results"),
    set_: SetOpt = None,
    dry_run: DryOpt = False,
    force: ForceOpt = False,
    backend: BackendOpt = None,
    ray_address: RayOpt = None,
    download: DownloadOpt = False,
    log: LogOpt = None,
    video: VideoOpt = False,
) -> None:
    """Ablate paper factors on a suite: each level becomes a variant of the suite's base agent."""
    from rlpd_cli import api

    suite = api.load_suite(suite_file or QUICKSTART, set_ or [], log=log, video=video)
    table = api.ablation_variants(factor, levels or [])
    runs = api.plan(suite, out, seeds=_seeds(seeds), tasks=_csv(tasks), variant_table=table)
    _execute(suite, runs, out, dry_run=dry_run, force=force, workers=workers, backend=backend,
             ray_address=ray_address, download=download)


def _execute(suite, runs, out: Path, **kw) -> None:
    from rlpd_cli import runner

    if kw.pop("dry_run"):
        show(console, runner.plan_table(suite, runs, out, force=kw["force"]))
        return
    command = "rlpd " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    result = runner.execute(suite, runs, out, console=console, **kw)
    console.print()
    show(console, runner.summary_table(result))
    report_cmd = f"rlpd report {shlex.quote(str(out / suite.name))}"
    if result.interrupted:
        console.print(f"[yellow]Interrupted.[/] Finished runs are kept; unfinished ones resume from their last "
                      f"checkpoint. Resume with the same command:\n  {command}")
        raise typer.Exit(130)
    _print_verdict(runs)
    console.print(f"Results: [bold]{out / suite.name}[/]   Report: [bold]{report_cmd}[/]")
    elsewhere = result.count(runner.ELSEWHERE)
    if elsewhere:
        console.print(f"{elsewhere} run(s) were taken over by another rlpd command on this results root and "
                      f"finish there: [bold]rlpd status {shlex.quote(str(out))}[/]")
    if not result.ok:
        failed = [r for s in ("failed", "diverged") for r in result.by_state.get(s, [])]
        stopped = result.by_state.get("interrupted", [])
        for run in failed[:10]:
            status = run.run_dir.read_status()
            first = str(status.get("error") or "").strip().splitlines()
            console.print(f"[red]{status.get('state')}[/] {escape(run.label)}: {escape(first[-1] if first else '')}\n"
                          f"  details: {run.run_dir.path / 'status.json'}, {run.run_dir.worker_log}")
        if stopped:  # a signal reached the workers, not this launcher (e.g. `kill -INT <worker pid>`, preemption)
            console.print(f"[yellow]{len(stopped)} run(s) interrupted[/] (a signal stopped their worker); they resume "
                          f"from their last checkpoint. Resume with the same command:\n  {command}")
            if not failed:
                raise typer.Exit(130)
        unfinished = sum(len(v) for k, v in result.by_state.items()
                         if k not in ("done", runner.ELSEWHERE, "interrupted"))
        raise RlpdError(f"{len(failed) or unfinished} run(s) did not finish",
                        hint="fix the cause and rerun the same command: finished runs are skipped")


def _print_verdict(runs) -> None:
    """Final score per task x variant (IQM [95 % CI] over seeds) and whether the best one is clearly ahead."""
    from rlpd_cli import runner

    scores, sentences = runner.verdict(runs)
    if not scores:
        return
    by_task: dict[str, list] = {}
    for s in scores:
        by_task.setdefault(s.task, []).append(s)
    for task, rows in by_task.items():
        parts = [f"{escape(r.variant)} {r.iqm:.0f}" + (f" [{r.lo:.0f}, {r.hi:.0f}]" if np.isfinite(r.lo) else "")
                 for r in sorted(rows, key=lambda r: -r.iqm)]
        n = max(r.n for r in rows)
        console.print(f"[bold]{escape(task)}[/] final score, IQM [95% CI] over {n} seed(s): " + "  ·  ".join(parts))
    for sentence in sentences:
        console.print(f"Verdict: {escape(sentence)}")


@app.command(epilog=EXIT_CODES)
def validate(suite_file: SuiteArg, set_: SetOpt = None) -> None:
    """Check a suite without running anything."""
    from rlpd_cli import runner

    suite = runner.load(suite_file, set_ or [])
    runs = runner.plan(suite, Path("results"))
    console.print(f"[green]ok[/] {suite_file}: suite {suite.name!r}, {len(suite.tasks)} task(s), "
                  f"{len(suite.variants)} variant(s), {len(suite.seed_list)} seed(s) -> {len(runs)} runs")


@app.command(epilog=EXIT_CODES)
def status(
    results_dir: Annotated[Path, typer.Argument(help="A results directory.")] = Path("results"),
    fmt: FormatOpt = "table",
    watch: Annotated[bool, typer.Option("--watch", help="Redraw every --interval seconds until no run is queued "
                                        "or running (Ctrl-C stops watching, never the runs).")] = False,
    interval: Annotated[float, typer.Option("--interval", min=0.2, help="Seconds between redraws.")] = 2.0,
) -> None:
    """The state of every run below a results directory (works for any backend, while it runs too)."""
    import time

    from rlpd_cli.api import status as status_rows
    from rlpd_cli.launch.progress import STYLE, fmt_duration

    fmt = check_format(fmt)

    def draw() -> list[dict]:
        rows = status_rows(results_dir)
        title = f"{len(rows)} run(s) in {results_dir}"
        if fmt != "table":
            emit(console, rows, fmt)
        else:
            shown = [{**r, "step": f"{r['step']:,}/{r['total_steps']:,}", "wall": fmt_duration(r["wall_time_s"])}
                     for r in rows]
            emit(console, shown, fmt, title=title, columns=["run", "state", "step", "score", "wall", "note"],
                 style=lambda col, v: STYLE.get(v) if col == "state" else None,
                 formatters={"score": lambda v: f"{v:.1f}" if isinstance(v, float) else "-", "note": str})
        return rows

    if not watch:
        draw()
        return
    while True:
        if console.is_terminal and fmt == "table":
            console.clear()
        rows = draw()
        if not any(r["state"] in ("queued", "running") for r in rows):
            return
        time.sleep(interval)


@app.command("tasks")
def tasks_cmd(fmt: FormatOpt = "table") -> None:
    """List known tasks: domain, dataset, and whether the dataset is available locally."""
    from rlpd_cli.envs.registry import list_tasks

    rows = [{"task": r["name"], "domain": r["domain"], "preset": r.get("preset"),
             "obs": "pixels" if r.get("pixels") else "state", "dataset": r.get("dataset"),
             "local": bool(r.get("available"))} for r in list_tasks()]
    emit(console, rows, fmt, title="Tasks", style=lambda col, v: ("green" if v else "dim") if col == "local" else None)
    if fmt == "table":
        console.print("[dim]Any dm_control task: `env: dmc:DOMAIN-TASK` with `pixels: true|false` in a suite's task "
                      "entry (pixel agents need agent.encoder: d4pg, e.g. preset: dmc_pixels).[/]")


@app.command("config")
def config_cmd(fmt: FormatOpt = "table") -> None:
    """Every agent field with its paper default, and the presets (json: both; csv: the fields)."""
    from rlpd_cli.specs import ALGO_PRESETS, DOMAIN_PRESETS, IQL_DOMAIN_PRESETS, AgentConfig

    fields = [{"field": name, "default": f.default, "meaning": f.description or ""}
              for name, f in AgentConfig.model_fields.items()]
    presets = [{"preset": f"{kind}: {name}", "fields": values}
               for kind, table in (("preset", DOMAIN_PRESETS), ("algo", ALGO_PRESETS))
               for name, values in table.items()]
    presets += [{"preset": f"algo: iql_finetune + preset: {name} (official IQL configs)", "fields": values}
                for name, values in IQL_DOMAIN_PRESETS.items()]
    fmt = check_format(fmt)
    if fmt == "json":
        console.file.write(to_json({"fields": fields, "presets": presets}) + "\n")
        return
    emit(console, fields, fmt, title="Agent fields (paper Table 1 defaults)", formatters={"default": repr})
    if fmt == "table":
        emit(console, presets, fmt, title="Presets (domain = Table 2; algo = named methods)",
             formatters={"fields": lambda v: cell_text(v) or "(paper defaults)"})


@app.command()
def factors(fmt: FormatOpt = "table") -> None:
    """List ablation factors, their levels and what each changes."""
    from rlpd_cli.ablations import factor_table

    emit(console, factor_table(), fmt, title="Ablation factors (rlpd ablate --factor NAME)")


@app.command()
def report(
    results_dir: Annotated[Path, typer.Argument(help="A results directory (any level above run dirs).")],
    out: Annotated[Path | None, typer.Option("--out", help="Where to write (default RESULTS_DIR/report).")] = None,
    formats: Annotated[str, typer.Option("--formats", help="Figure formats, comma-separated: png,svg,pdf.")] = "png",
    reference: Annotated[str, typer.Option("--reference", help="Variant for probability of improvement.")] = "rlpd",
    fmt: Annotated[str, typer.Option("--format", help="Terminal summary: table, or csv / json (the rows of "
                                     "summary.csv on stdout; warnings go to stderr).")] = "table",
    label: Annotated[list[str] | None, typer.Option("--label", help=(
        "VARIANT=NAME: the variant's name in figures, e.g. --label iql='Prior SoTA (IQL)'; wins over the "
        "variant's `label:` in the suite. Repeatable."))] = None,
) -> None:
    """Tables, learning curves, aggregate statistics, ablation plots and a one-file index.html from run dirs.

    curves_domains.png is the paper's main figure per domain (every variant of the results, e.g. RLPD,
    SACfD, the prior SoTA and Online); offline pre-training (IQL) is drawn shaded at negative steps.
    """
    from rlpd_cli.report import build_report

    names = {}
    for item in label or []:
        variant, sep, name = item.partition("=")
        if not sep or not variant.strip() or not name.strip():
            raise RlpdError(f"--label {item!r}: expected VARIANT=NAME, e.g. --label iql='Prior SoTA (IQL)'")
        names[variant.strip()] = name.strip()
    fmt = check_format(fmt)
    result = build_report(results_dir, out=out, formats=tuple(_csv(formats) or ["png"]), reference=reference,
                          console=console if fmt == "table" else None, labels=names)
    if fmt != "table":
        for w in result.warnings:
            err_console.print(f"[yellow]warning:[/] {escape(w)}", highlight=False)
        emit(console, result.summary.to_dict("records"), fmt, columns=list(result.summary.columns))


# -- rlpd data ... ---------------------------------------------------------------------------------------
@data_app.command("list")
def data_list() -> None:
    """Known datasets (local or not) with size and path."""
    from rlpd_cli.data.store import datasets_root, list_datasets

    table = Table(title=f"Datasets (store: {datasets_root()})")
    for col in ("id", "local", "episodes", "size (MB)", "path"):
        table.add_column(col, overflow="fold")
    for row in list_datasets():
        size = row.get("size_mb")
        table.add_row(row["id"], "[green]yes[/]" if row.get("local") else "[dim]no[/]",
                      str(row.get("episodes") or "-"), f"{size:.1f}" if size else "-", str(row.get("path") or "-"))
    show(console, table)


@data_app.command("download")
def data_download(dataset_id: Annotated[str, typer.Argument(help="Minari dataset id, e.g. D4RL/antmaze/umaze-v1")]):
    """Download a Minari dataset into the store (needs `pip install -e '.[download]'` and internet)."""
    from rlpd_cli.data.store import download_dataset

    path = download_dataset(dataset_id)
    console.print(f"[green]downloaded[/] {dataset_id} -> {path}")


@data_app.command("import")
def data_import(path: Annotated[Path, typer.Argument(help=(
        "A Minari dataset directory, a D4RL HDF5 file, or V-D4RL data (a root holding "
        "main/<domain_task>/<level>/64px/*.npz, or one 64px folder)."))]):
    """Copy a dataset you already have into the store."""
    from rlpd_cli.data.store import import_dataset

    dataset_id = import_dataset(str(path))
    console.print(f"[green]imported[/] {path} as {dataset_id}")


@data_app.command("generate")
def data_generate(
    name: Annotated[str, typer.Argument(help="Embedded dataset or task name, e.g. pointmaze-umaze, "
                                             "hopper-medium-gen; with --policies, the body you trained.")],
    force: Annotated[bool, typer.Option("--force", help="Regenerate even if it exists.")] = False,
    policies: Annotated[Path | None, typer.Option("--policies", help=(
        "Behaviour policies written by `rlpd data train-behaviour` (its --policies dir): roll out NAME's "
        "--level from there (your own env).") )] = None,
    level: Annotated[str, typer.Option("--level", help="With --policies: random | medium | medium-replay | "
                                                       "expert | medium-expert.")] = "medium",
    size: Annotated[int, typer.Option("--size", min=1, help="With --policies: transitions per rolled-out "
                                                           "level.")] = 100_000,
    seed: Annotated[int, typer.Option("--seed", help="With --policies: rollout seed (same seed, same data).")] = 0,
) -> None:
    """Build an embedded dataset (written with minari's own API). No download.

    PointMaze: a scripted expert. `<body>-<level>-gen`: D4RL-style rollouts of the shipped SAC behaviour
    policies. `dmc-cartpole-swingup-<level>-gen`: V-D4RL-format 64px npz episodes of the shipped state SAC
    policies, rendered every step. With --policies: the same generator on your own env's policies, as
    rlpd/NAME/LEVEL-v0.
    """
    import time

    from rlpd_cli.data.store import generate_dataset
    from rlpd_cli.runner import progress_callback

    started = time.perf_counter()
    with progress_callback(console, f"generating {name}") as cb:
        if policies is not None:
            from rlpd_cli.data.behaviour import generate_from_policies

            dataset_id = generate_from_policies(name, policies, level, size, seed, progress=cb, force=force)
        else:
            dataset_id = generate_dataset(name, progress=cb, force=force)
    from rlpd_cli.data.behaviour import dataset_summary
    from rlpd_cli.data.pixel_behaviour import pixel_summary
    from rlpd_cli.data.vd4rl import is_generated_vd4rl_ref

    summary = pixel_summary(dataset_id) if is_generated_vd4rl_ref(dataset_id) else dataset_summary(dataset_id)
    console.print(f"[green]generated[/] {dataset_id}  {summary}  ({time.perf_counter() - started:.0f} s)",
                  highlight=False)


@data_app.command("train-behaviour")
def data_train_behaviour(
    body: Annotated[str, typer.Argument(help="hopper | halfcheetah | walker2d, or a name for your own env "
                                             "(with --env).")],
    env: Annotated[str | None, typer.Option("--env", help=(
        "Gymnasium env id for your own body, or dmc:DOMAIN-TASK (dm_control proprio, action repeat 2)."))] = None,
    steps: Annotated[int | None, typer.Option("--steps", min=1, help="Env steps of SAC (default 200000).")] = None,
    work_dir: Annotated[Path | None, typer.Option("--work-dir", help=(
        "Training state (resumable): default ~/.rlpd/behaviour/BODY.") )] = None,
    policies: Annotated[Path | None, typer.Option("--policies", help=(
        "Where the chosen medium/expert policies, the medium-replay buffer and BODY.json go: default "
        "WORK_DIR/policies. rlpd_cli/data/policies is where the shipped ones live.") )] = None,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    eval_every: Annotated[int, typer.Option("--eval-every", min=1, help="Env steps between evaluations "
                                                                       "(and checkpoints).")] = 5_000,
    start_training: Annotated[int, typer.Option("--start-training", min=0, help="Uniform random steps before "
                                                                              "SAC's first update.")] = 5_000,
) -> None:
    """Train a behaviour policy with plain SAC, then pick medium (a third of expert) and expert.

    Resumable: run the same command again after a stop (Ctrl-C checkpoints). Prints one line per evaluation.
    """
    import time

    from rlpd_cli.data.behaviour import finalize_behaviour, train_behaviour

    work_dir = work_dir or Path.home() / ".rlpd" / "behaviour" / body
    policies = policies or work_dir / "policies"
    started = time.perf_counter()

    def show(row: dict) -> None:
        rate = ""
        if row["wall_time_s"] > 0 and row["step"] > 0:
            rate = f"  {row['step'] / row['wall_time_s']:.0f} steps/s"
            eta = (row["total_steps"] - row["step"]) * row["wall_time_s"] / row["step"]
            rate += f", eta {eta / 60:.0f} min"
        console.print(f"step {row['step']:>8}/{row['total_steps']}  return {row['return_mean']:8.1f} "
                      f"± {row['return_std']:6.1f}  {row['wall_time_s'] / 60:6.1f} min{rate}", highlight=False)

    console.print(f"training {body} in {work_dir} (resumes if stopped; Ctrl-C checkpoints)")
    train_behaviour(body, work_dir, steps=steps, env_id=env, seed=seed, eval_every=eval_every,
                    start_training=start_training, progress=show)
    record = finalize_behaviour(work_dir, policies, log=lambda m: console.print(m, highlight=False))
    console.print(
        f"[green]done[/] {body}: {record['trained_steps']} steps in {record['train_wall_time_s'] / 60:.0f} min "
        f"({record['cpu']}); expert return {record['expert_return']:.1f} (step {record['expert_step']}), "
        f"medium {record['medium_return']:.1f} (step {record['medium_step']}), random "
        f"{record['random_return']:.1f}; wrote {policies} ({time.perf_counter() - started:.0f} s this call)",
        highlight=False)


def _stop_like_ctrl_c(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main() -> None:
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    # `kill`, a scheduler's preemption and a launcher started with `nohup ... &` (which the shell starts with
    # SIGINT ignored) all send SIGTERM: stop as on Ctrl-C, checkpointing the workers, instead of dying and
    # leaving them running unsupervised.
    signal.signal(signal.SIGTERM, _stop_like_ctrl_c)
    try:
        app(prog_name="rlpd")
    except RlpdError as exc:
        if _debug["on"]:
            raise
        err_console.print(f"[bold red]error:[/] {escape(exc.message)}", highlight=False)
        if exc.hint:
            err_console.print(f"  [yellow]hint:[/] {escape(exc.hint)}", highlight=False)
        sys.exit(exc.exit_code if not isinstance(exc, SuiteError) else 2)
    except KeyboardInterrupt:
        err_console.print("[yellow]interrupted[/]")
        sys.exit(130)
