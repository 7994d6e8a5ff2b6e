"""Scriptable output through the real CLI: piped tables keep whole names, csv/json carry the same rows,
completion, --version, exit codes in --help, and the --set error for agent fields."""

from __future__ import annotations

import csv
import io
import json
import os

from rlpd_cli import __version__
from tests.test_runner import rlpd, tiny_suite


def test_piped_tasks_table_keeps_whole_names_and_json_csv_round_trip(minari_store):
    env = {"COLUMNS": "60"}  # narrower than any row: rich would cut names to "antmaze-umaze-dive…"
    table = rlpd("tasks", env=env)
    assert table.returncode == 0, table.stderr
    assert "…" not in table.stdout
    diverse = [ln for ln in table.stdout.splitlines() if "diverse" in ln]  # what `rlpd tasks | grep diverse` finds
    rows = json.loads(rlpd("tasks", "--format", "json", env=env).stdout)
    assert len(diverse) == sum("diverse" in r["task"] or "diverse" in (r["dataset"] or "") for r in rows)
    for row in rows:  # every row of the json is one line of the table, with its full name and dataset id
        (line,) = [ln for ln in table.stdout.splitlines() if f" {row['task']} " in ln]
        assert (row["dataset"] or "-") in line and ("yes" if row["local"] else "no") in line
    assert any(r["task"] == "antmaze-umaze-diverse" and r["dataset"] == "D4RL/antmaze/umaze-diverse-v1" for r in rows)
    assert next(r for r in rows if r["task"] == "pointmaze-umaze")["local"] is True
    parsed = list(csv.DictReader(io.StringIO(rlpd("tasks", "--format", "csv").stdout)))
    assert [r["task"] for r in parsed] == [r["task"] for r in rows]
    assert [r["dataset"] for r in parsed] == [r["dataset"] or "" for r in rows]


def test_factors_and_config_formats_carry_the_same_rows():
    factors = json.loads(rlpd("factors", "--format", "json").stdout)
    table = rlpd("factors", env={"COLUMNS": "50"}).stdout
    assert {f["name"] for f in factors} >= {"layernorm", "cdq", "entropy", "depth", "sampling", "utd"}
    for f in factors:
        assert any(f" {f['name']} " in ln and f["changes"] in ln for ln in table.splitlines())
    config = json.loads(rlpd("config", "--format", "json").stdout)
    fields = {f["field"]: f["default"] for f in config["fields"]}
    assert fields["utd"] == 20 and fields["ensemble_size"] == 10 and fields["target_entropy"] is None
    assert {"preset": "preset: antmaze", "fields": {"num_min_qs": 1, "backup_entropy": False, "num_layers": 3}} \
        in config["presets"]
    as_csv = list(csv.DictReader(io.StringIO(rlpd("config", "--format", "csv").stdout)))
    assert [r["field"] for r in as_csv if r["section"] == "agent"] == list(fields)
    assert [r["field"] for r in as_csv if r["section"] == "budget"] == [f["field"] for f in config["budget"]]
    bad = rlpd("tasks", "--format", "yaml")
    assert bad.returncode == 2 and "expected one of table, csv, json" in bad.stderr  # a usage error (issue 27)


def test_dry_run_in_a_pipe_prints_whole_run_dirs(tmp_path, minari_store):
    out = tmp_path / "a-results-directory-with-a-rather-long-name"
    result = rlpd("run", str(tiny_suite(tmp_path, variants="rlpd: {}\n  a-variant-with-a-long-name: {utd: 1}")),
                  "--out", str(out), "--dry-run", env={"COLUMNS": "70"})
    assert result.returncode == 0, result.stderr
    from rlpd_cli import api

    for run in api.plan(api.load_suite(tmp_path / "tiny.yaml"), out):
        assert str(run.run_dir.path.relative_to(out / "tiny")) in result.stdout
    assert str(out / "tiny") in result.stdout


def test_set_unknown_agent_field_keeps_its_prefix_and_lists_agent_fields(tmp_path):
    result = rlpd("run", str(tiny_suite(tmp_path)), "--set", "agent.nonsense=3", "--dry-run")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "--set agent.nonsense=3: agent.nonsense" in result.stderr
    allowed = result.stderr.split("allowed keys: ", 1)[1].split("\n", 1)[0]
    assert {"actor_lr", "algo", "backup_entropy", "utd"} <= set(allowed.split(", ")) and "launcher" not in allowed
    budget = rlpd("run", str(tiny_suite(tmp_path)), "--set", "budget.evel_every=3", "--dry-run")
    assert budget.returncode == 2 and "--set budget.evel_every=3: budget.evel_every" in budget.stderr
    assert "did you mean 'eval_every'" in budget.stderr and budget.stderr.count("did you mean") == 1  # said once


def test_version_exit_codes_and_completion():
    version = rlpd("--version")
    assert version.returncode == 0 and version.stdout.strip() == f"rlpd {__version__}"
    help_text = rlpd("--help", env={"COLUMNS": "200"}).stdout
    assert "Exit codes: 0 success" in help_text and "130 interrupted" in help_text and "--install-completion" in help_text
    assert "Exit codes" in rlpd("run", "--help", env={"COLUMNS": "200"}).stdout

    def complete(words: str) -> list[str]:
        cword = len(words.split()) - (0 if words.endswith(" ") else 1)
        env = {"_RLPD_COMPLETE": "complete_bash", "COMP_WORDS": words, "COMP_CWORD": str(cword)}
        result = rlpd(env=env)
        assert result.returncode == 0, result.stderr
        return result.stdout.split()

    assert complete("rlpd ta") == ["tasks"]
    assert complete("rlpd ablate --factor lay") == ["layernorm"]
    assert "pointmaze-umaze,antmaze-large-diverse" in complete("rlpd run x.yaml --tasks pointmaze-umaze,antmaze-la")
    suites = complete("rlpd validate ")
    assert any(s.endswith(os.path.join("suites", "quickstart.yaml")) for s in suites)
    assert complete("rlpd validate suites/quick") == ["suites/quickstart.yaml"]
