"""The `rlpd` command line. Commands parse, call the library, and render; nothing else lives here."""

from __future__ import annotations

import os
import shlex
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from rlpd_cli.errors import RlpdError, SuiteError

app = typer.Typer(help="RLPD experiment runner: suites of tasks x seeds x variants, run dirs, reports.",
                  no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)
data_app = typer.Typer(help="Offline datasets: list, download, import, generate.", no_args_is_help=True)
app.add_typer(data_app, name="data")
console = Console()
err_console = Console(stderr=True, soft_wrap=True)

EMBEDDED_SUITES = Path(__file__).resolve().parent.parent / "suites"
QUICKSTART = EMBEDDED_SUITES / "quickstart.yaml"
_debug = {"on": False}


@app.callback()
def _root(debug: Annotated[bool, typer.Option("--debug", help="Show Python tracebacks for errors.")] = False):
    _debug["on"] = debug


def _csv(value: str | None) -> list[str] | None:
    return [v.strip() for v in value.split(",") if v.strip()] if value else None


# -- options shared by `run` and `ablate` -----------------------------------------------------------------
SeedsOpt = Annotated[int | None, typer.Option("--seeds", help="Seed count (0..N-1); overrides the suite's.")]
TasksOpt = Annotated[str | None, typer.Option("--tasks", help="Comma-separated subset of the suite's tasks.")]
WorkersOpt = Annotated[int | None, typer.Option("--workers", help="Concurrent runs (default: CPU count).")]
OutOpt = Annotated[Path, typer.Option("--out", help="Results root; runs land in OUT/<suite>/<task>/<variant>/.")]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="Override a field: --set agent.utd=5 "
                                                  "--set budget.steps=20000 (repeatable).")]
DryOpt = Annotated[bool, typer.Option("--dry-run", help="Print the planned runs and stop; writes nothing.")]
ForceOpt = Annotated[bool, typer.Option("--force", help="Rerun finished runs (their old results are deleted).")]
BackendOpt = Annotated[str | None, typer.Option("--backend", help="local | ray | slurm (default: the suite's).")]
RayOpt = Annotated[str | None, typer.Option("--ray-address", help="Ray cluster address (default: start local).")]
DownloadOpt = Annotated[bool, typer.Option("--download", help="Download missing Minari datasets first.")]


@app.command()
def run(
    suite_file: Annotated[Path, typer.Argument(help="Suite YAML, e.g. suites/quickstart.yaml")],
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
) -> None:
    """Run a suite: every task x variant x seed, skipping runs that already finished."""
    from rlpd_cli import runner

    suite = runner.load(suite_file, set_ or [])
    runs = runner.plan(suite, out, seeds=seeds, tasks=_csv(tasks), variants=_csv(variants))
    _execute(suite, runs, out, dry_run=dry_run, force=force, workers=workers, backend=backend,
             ray_address=ray_address, download=download)


@app.command()
def ablate(
    factor: Annotated[list[str], typer.Option("--factor", help="Factor to ablate (repeat for a grid); "
                                              "see `rlpd factors`.")],
    suite_file: Annotated[Path | None, typer.Option("--suite", help="Suite YAML (default: the quickstart).")] = None,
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
) -> None:
    """Ablate paper factors on a suite: each level becomes a variant of the suite's base agent."""
    from rlpd_cli import runner

    suite = runner.load(suite_file or QUICKSTART, set_ or [])
    table = runner.ablation_variants(factor, levels or [])
    runs = runner.plan(suite, out, seeds=seeds, tasks=_csv(tasks), variant_table=table)
    _execute(suite, runs, out, dry_run=dry_run, force=force, workers=workers, backend=backend,
             ray_address=ray_address, download=download)


def _execute(suite, runs, out: Path, **kw) -> None:
    from rlpd_cli import runner

    if kw.pop("dry_run"):
        console.print(runner.plan_table(suite, runs, out))
        return
    command = "rlpd " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    result = runner.execute(suite, runs, out, console=console, **kw)
    console.print()
    console.print(runner.summary_table(result))
    report_cmd = f"rlpd report {shlex.quote(str(out / suite.name))}"
    if result.interrupted:
        console.print(f"[yellow]Interrupted.[/] Finished runs are kept; unfinished ones resume from their last "
                      f"checkpoint. Resume with the same command:\n  {command}")
        raise typer.Exit(130)
    console.print(f"Results: [bold]{out / suite.name}[/]   Report: [bold]{report_cmd}[/]")
    if not result.ok:
        failed = [r for s in ("failed", "diverged") for r in result.by_state.get(s, [])]
        for run in failed[:10]:
            status = run.run_dir.read_status()
            first = str(status.get("error") or "").strip().splitlines()
            console.print(f"[red]{status.get('state')}[/] {escape(run.label)}: {escape(first[-1] if first else '')}\n"
                          f"  details: {run.run_dir.path / 'status.json'}, {run.run_dir.worker_log}")
        raise RlpdError(f"{len(failed)} run(s) did not finish",
                        hint="fix the cause and rerun the same command: finished runs are skipped")


@app.command()
def validate(suite_file: Annotated[Path, typer.Argument(help="Suite YAML to check.")],
             set_: SetOpt = None) -> None:
    """Check a suite without running anything."""
    from rlpd_cli import runner

    suite = runner.load(suite_file, set_ or [])
    runs = runner.plan(suite, Path("results"))
    console.print(f"[green]ok[/] {suite_file}: suite {suite.name!r}, {len(suite.tasks)} task(s), "
                  f"{len(suite.variants)} variant(s), {len(suite.seed_list)} seed(s) -> {len(runs)} runs")


@app.command()
def status(results_dir: Annotated[Path, typer.Argument(help="A results directory.")] = Path("results")) -> None:
    """The state of every run below a results directory (works for any backend, while it runs too)."""
    from rlpd_cli.launch.progress import STYLE, fmt_duration
    from rlpd_cli.results import find_run_dirs

    runs = list(find_run_dirs(results_dir)) if results_dir.is_dir() else []
    if not runs:
        raise RlpdError(f"{results_dir}: no run directories found",
                        hint="run a suite first, e.g. `rlpd run suites/quickstart.yaml`")
    table = Table(title=f"{len(runs)} run(s) in {results_dir}")
    for col in ("run", "state", "step", "score", "wall", "note"):
        table.add_column(col, overflow="fold")
    for rd in runs:
        st = rd.read_status()
        state = st.get("state", "queued")
        score = st.get("latest_score")
        note = str(st.get("error") or "").strip().splitlines()
        table.add_row(str(rd.path.relative_to(results_dir)), f"[{STYLE.get(state, '')}]{state}[/]",
                      f"{st.get('step', 0):,}/{st.get('total_steps', 0):,}",
                      f"{score:.1f}" if isinstance(score, int | float) else "-",
                      fmt_duration(st.get("wall_time_s")), escape(note[-1][:100]) if note and state != "done" else "")
    console.print(table)


@app.command("tasks")
def tasks_cmd() -> None:
    """List known tasks: domain, dataset, and whether the dataset is available locally."""
    from rlpd_cli.envs.registry import list_tasks

    table = Table(title="Tasks")
    for col in ("task", "domain", "preset", "obs", "dataset", "local"):
        table.add_column(col)
    for row in list_tasks():
        table.add_row(row["name"], row["domain"], str(row.get("preset") or "-"),
                      "pixels" if row.get("pixels") else "state", str(row.get("dataset") or "-"),
                      "[green]yes[/]" if row.get("available") else "[dim]no[/]")
    console.print(table)
    console.print("[dim]Any dm_control task: `env: dmc:DOMAIN-TASK` with `pixels: true|false` in a suite's task "
                  "entry (pixel agents need agent.encoder: d4pg, e.g. preset: dmc_pixels).[/]")


@app.command("config")
def config_cmd() -> None:
    """Every agent field with its paper default, and the presets."""
    from rlpd_cli.specs import ALGO_PRESETS, DOMAIN_PRESETS, agent_field_docs

    table = Table(title="Agent fields (paper Table 1 defaults)")
    for col in ("field", "default", "meaning"):
        table.add_column(col, overflow="fold")
    for name, default, doc in agent_field_docs():
        table.add_row(name, default, doc)
    console.print(table)
    presets = Table(title="Presets (domain = Table 2; algo = named methods)")
    presets.add_column("preset")
    presets.add_column("fields", overflow="fold")
    for name, fields in {**{f"preset: {k}": v for k, v in DOMAIN_PRESETS.items()},
                         **{f"algo: {k}": v for k, v in ALGO_PRESETS.items()}}.items():
        presets.add_row(name, ", ".join(f"{k}={v}" for k, v in fields.items()) or "(paper defaults)")
    console.print(presets)


@app.command()
def factors() -> None:
    """List ablation factors, their levels and what each changes."""
    from rlpd_cli.ablations import factor_table

    table = Table(title="Ablation factors (rlpd ablate --factor NAME)")
    rows = factor_table()
    for col in rows[0]:
        table.add_column(col, overflow="fold")
    for row in rows:
        table.add_row(*(str(v) for v in row.values()))
    console.print(table)


@app.command()
def report(
    results_dir: Annotated[Path, typer.Argument(help="A results directory (any level above run dirs).")],
    out: Annotated[Path | None, typer.Option("--out", help="Where to write (default RESULTS_DIR/report).")] = None,
    formats: Annotated[str, typer.Option("--formats", help="Figure formats, comma-separated: png,svg,pdf.")] = "png",
    reference: Annotated[str, typer.Option("--reference", help="Variant for probability of improvement.")] = "rlpd",
) -> None:
    """Tables, learning curves, aggregate statistics and ablation plots from run directories."""
    from rlpd_cli.report import build_report

    build_report(results_dir, out=out, formats=tuple(_csv(formats) or ["png"]), reference=reference,
                 console=console)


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
    console.print(table)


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
    name: Annotated[str, typer.Argument(help="Embedded dataset or task name, e.g. pointmaze-umaze.")],
    force: Annotated[bool, typer.Option("--force", help="Regenerate even if it exists.")] = False,
) -> None:
    """Build an embedded dataset (scripted expert, written with minari's own API). No download."""
    from rlpd_cli.data.store import generate_dataset
    from rlpd_cli.runner import progress_callback

    with progress_callback(console, f"generating {name}") as cb:
        dataset_id = generate_dataset(name, progress=cb, force=force)
    console.print(f"[green]generated[/] {dataset_id}")


def main() -> None:
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    try:
        app()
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
