"""Suite specs: the pydantic models read from YAML (`Suite`, `TaskEntry`, `Budget`, `RunSpec`), loading with
file:line errors, and the run-id hash.

The agent's fields, the paper's defaults and presets are `rlpd_cli.agents.config` (re-exported here, so
`from rlpd_cli.specs import AgentConfig` keeps working); this module adds how a suite layers them.
"""

from __future__ import annotations

import difflib
import hashlib
import json
from pathlib import Path
from typing import Any, ClassVar, Literal

import yaml
from pydantic import BaseModel, Field, ValidationError, field_validator

from rlpd_cli.agents.config import (
    AgentConfig,
    ConfigModel,
    resolve_agent,
)
from rlpd_cli.errors import SuiteError
from rlpd_cli.tasks.registry import task_names, task_uses_pixels

# Fields added after run ids were first published: left out of the run-id hash while at their default, so
# every run planned before they existed keeps its id (and is not rerun). Add new AgentConfig / Budget /
# TaskEntry fields here; tests/test_specs.py and tests/test_pixels.py pin the ids of fixed RunSpecs.
HASH_OMIT_AT_DEFAULT: dict[str, tuple[str, ...]] = {
    "agent": ("expectile", "awr_beta", "awr_max_weight", "value_lr", "actor_dropout", "actor_lr_cosine_steps",
              "reward_return_scale", "encoder", "cql_alpha", "cql_n_actions", "calql_bound", "cql_max_target_backup",
              "cql_temp", "cql_lagrange", "cql_target_action_gap", "critic_num_layers", "train_reward_scale",
              "train_reward_bias", "wsrl_pretrain", "n_step", "update_every", "seed_steps", "feature_dim",
              "stddev_start", "stddev_end", "stddev_steps", "stddev_clip", "num_agents", "finetune_actor_lr", "cql_bc_steps",
              "ratio_temperature", "ratio_lr", "ratio_batch_size", "init_online_fraction"),
    "budget": ("pretrain_steps", "pretrain_eval_every", "warmup_steps"),
    "task": ("pixels",),
}
# Fields that came with a changed default (the official init and decay mask). Every run made before
# they existed behaved as the value given here, not as the new default. At that value a field is left out of
# the run id, so asking for the old behaviour (`kernel_init: he_normal`) plans the old run ids and finds their
# finished runs; at any other value, the new default included, it is hashed, so a run made with the old init is
# never skipped as done for the new one. A run.json written before the field existed reads with this value.
LEGACY_VALUES: dict[str, dict[str, Any]] = {
    "agent": {"kernel_init": "he_normal", "weight_decay_mask": "kernels"},
}


def with_legacy_values(section: str, dumped: dict[str, Any]) -> dict[str, Any]:
    """`dumped` (a run.json section) with the LEGACY_VALUES of the fields it predates filled in."""
    return {**LEGACY_VALUES.get(section, {}), **dumped}



class Budget(ConfigModel):
    """How long a run trains and how often it evaluates."""

    steps: int = Field(300_000, ge=1, le=100_000_000, description=(
        "Environment steps of online interaction (for bc, which never acts: its gradient steps)."))
    start_training: int = Field(5_000, ge=0, description=(
        "Env steps with uniform random actions before the first update (online buffer warm-up); ignored by "
        "iql_finetune, calql and off2on (act with their pre-trained policy from step 1), wsrl (budget.warmup_steps), "
        "bc (never acts) and an agent with agent.seed_steps (drqv2)."))
    eval_every: int = Field(5_000, ge=1, description="Env steps between evaluations (also at step 0 and the end).")
    eval_episodes: int = Field(100, ge=1, le=10_000, description="Episodes per evaluation (paper: 100).")
    log_every: int = Field(1_000, ge=1, description="Env steps between rows of train.csv.")
    checkpoint_every: int = Field(50_000, ge=1, description=(
        "Env steps between checkpoints (for resume); gradient steps during pre-training."))
    pretrain_steps: int = Field(0, ge=0, le=100_000_000, description=(
        "Offline gradient steps before the online phase, for algos that pre-train (iql_finetune, calql, wsrl, off2on); "
        "logged at "
        "steps -pretrain_steps..0. Set to 0 in the resolved run of every other algo (they ignore it)."))
    pretrain_eval_every: int | None = Field(None, ge=1, description=(
        "Gradient steps between evaluations during pre-training; None means eval_every."))
    warmup_steps: int | None = Field(None, ge=0, le=100_000_000, description=(
        "wsrl: env steps after pre-training that act with the frozen pre-trained policy into the empty online "
        "buffer before the first update (updates start after max(warmup_steps, online rows per batch)); None "
        "means 5000 (the official WSRL scripts'). Set to None in the resolved run of every other algo."))
    video_every: int = Field(0, ge=0, description=(
        "Render one evaluation episode to RUN/videos/step_<n>.mp4 at every evaluation whose step is a "
        "multiple of this (1 = every evaluation; 0 = no videos). Does not change results: not in the run id."))

    keep_buffer: bool = Field(False, description=(
        "Keep the online replay buffer of a finished run as RUN/replay_buffer.npz, for `rlpd data export` (an "
        "interrupted run's checkpoint holds it anyway). Does not change results: not in the run id."))

    # Fields that only add output: left out of the run id, so turning them on keeps a run's id and results.
    UNHASHED: ClassVar[frozenset[str]] = frozenset({"video_every", "keep_buffer"})


def plain_dir_name(name: str, what: str) -> str:
    """`name` when it is one plain directory name (a suite's, task's or variant's folder under the results root);
    `.`, `..`, a leading dot, a path separator or a control character would put runs outside their suite's
    folder (or hide them)."""
    if not name or name.startswith(".") or any(c in name for c in "/\\") or any(ord(c) < 32 for c in name):
        raise ValueError(f"{what} name {name!r} cannot be used as a directory name (it must be one plain folder "
                         f"name: no '/', no leading '.', not '.' or '..')")
    return name


class TaskEntry(ConfigModel):
    """A task in a suite: a registered name, or your own env + dataset."""

    name: str = Field(description="Registered task name (see `rlpd tasks`) or a label for your own task.")
    env: str | None = Field(None, description="Gymnasium env id for your own task (registered tasks know theirs).")
    env_kwargs: dict[str, Any] = Field(default_factory=dict, description="Extra kwargs for gymnasium.make.")
    dataset: str | None = Field(None, description="Minari dataset id, or a path to a Minari dataset / D4RL HDF5.")
    ref_min_score: float | None = Field(None, description="Return that normalizes to 0 (your own task).")
    ref_max_score: float | None = Field(None, description="Return that normalizes to 100 (your own task).")
    reward_scale: float = Field(1.0, description="Training reward r' = reward_scale * r + reward_bias.")
    reward_bias: float = Field(0.0, description="See reward_scale. Never applied to evaluation returns.")
    agent: dict[str, Any] = Field(default_factory=dict, description="Agent overrides for this task only.")
    budget: dict[str, Any] = Field(default_factory=dict, description="Budget overrides for this task only.")
    # Added after run ids existed: left out of the run id when unset.
    pixels: bool | None = Field(None, description=(
        "Observe 64x64 camera frames (stacked x3) instead of state; for `env: dmc:DOMAIN-TASK`. Unset: the "
        "task's own (V-D4RL tasks: true; dm_control envs: false)."))

    @field_validator("name")
    @classmethod
    def _plain_name(cls, value: str) -> str:
        return plain_dir_name(value, "task")

    @property
    def is_custom(self) -> bool:
        return self.env is not None


class LauncherConfig(ConfigModel):
    """Where runs execute. CLI flags override these."""

    backend: Literal["local", "ray", "slurm"] = Field("local", description="local subprocesses, Ray, or Slurm.")
    workers: int | None = Field(None, ge=1, le=4096, description="Concurrent runs; default = CPU count (local).")
    ray_address: str | None = Field(None, description="Ray cluster address; None starts/joins a local one.")
    slurm: dict[str, Any] = Field(default_factory=dict, description=(
        "submitit executor parameters, e.g. {partition: gpu, timeout_min: 600, gpus_per_node: 1}."))


class LoggingConfig(ConfigModel):
    """Experiment trackers each run also logs to. The CSVs stay the record; a failing tracker never fails a run."""

    trackers: list[Literal["wandb", "tensorboard"]] = Field(default_factory=list, description=(
        "wandb (pip install -e '.[wandb]'): one W&B run per rlpd run; tensorboard (.[tensorboard]): event files "
        "in RUN/tensorboard/. `--log wandb,tensorboard` sets this."))
    wandb_project: str = Field("rlpd", description="W&B project.")
    wandb_entity: str | None = Field(None, description="W&B entity (team or user); None = your default.")
    wandb_mode: Literal["online", "offline", "disabled"] | None = Field(None, description=(
        "W&B mode; None = W&B's own default (WANDB_MODE, else online)."))

    @field_validator("trackers")
    @classmethod
    def _unique(cls, value: list[str]) -> list[str]:
        return list(dict.fromkeys(value))


class Overrides(ConfigModel):
    """Fields that win over everything else (what `--set` writes)."""

    agent: dict[str, Any] = Field(default_factory=dict)
    budget: dict[str, Any] = Field(default_factory=dict)


class Suite(ConfigModel):
    """A suite: tasks x seeds x variants, with one base agent and budget."""

    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$", description="Suite name; results land in OUT/<name>/.")
    description: str = ""
    seeds: int | list[int] = Field(3, description="A count (seeds 0..N-1) or an explicit list of seeds.")
    budget: Budget = Field(default_factory=Budget)
    agent: dict[str, Any] = Field(default_factory=dict, description="Base agent: AgentConfig fields.")
    tasks: list[TaskEntry] = Field(min_length=1)
    variants: dict[str, dict[str, Any]] = Field(default_factory=lambda: {"rlpd": {}}, description=(
        "Variant name -> agent fields (e.g. {algo: iql_finetune}); a `label:` key is not an agent field but the "
        "variant's name in figures (e.g. 'Prior SoTA (IQL)'), and a `budget:` mapping holds budget fields for "
        "this variant only (e.g. {algo: wsrl, budget: {warmup_steps: 0}}), over the task's and under --set."))
    launcher: LauncherConfig = Field(default_factory=LauncherConfig)
    logging: LoggingConfig = Field(default_factory=LoggingConfig, description="Experiment trackers (W&B, TensorBoard).")
    overrides: Overrides = Field(default_factory=lambda: Overrides(), description=(
        "Agent/budget fields that win over every task and variant; `--set agent.X=V` writes here."))

    @field_validator("tasks", mode="before")
    @classmethod
    def _names_to_entries(cls, value: Any) -> Any:
        if isinstance(value, list):
            return [{"name": v} if isinstance(v, str) else v for v in value]
        return value

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, value: int | list[int]) -> int | list[int]:
        if isinstance(value, int) and not 1 <= value <= 10_000:
            raise ValueError("seeds must be a count between 1 and 10000, or a list of seeds")
        if isinstance(value, list) and (not value or len(set(value)) != len(value)):
            raise ValueError("seeds must be a non-empty list without duplicates")
        return value

    @field_validator("variants")
    @classmethod
    def _variants(cls, value: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        if not value:
            raise ValueError("variants must name at least one variant (or be left out for the default 'rlpd')")
        for name in value:
            plain_dir_name(name, "variant")
        return {k: (v or {}) for k, v in value.items()}

    @field_validator("name")
    @classmethod
    def _plain_name(cls, value: str) -> str:
        return plain_dir_name(value, "suite")

    @property
    def seed_list(self) -> list[int]:
        return seed_list(self.seeds)


def seed_list(seeds: int | list[int]) -> list[int]:
    """A seed count N (seeds 0..N-1) or an explicit list of seeds, as the list of seeds."""
    return list(range(seeds)) if isinstance(seeds, int) else list(seeds)


class RunSpec(ConfigModel):
    """One run, fully resolved: everything needed to rerun it. Written as run.json."""

    suite: str
    task: TaskEntry
    variant: str
    seed: int
    agent: AgentConfig
    budget: Budget
    factors: dict[str, str] = Field(default_factory=dict, description="Ablation factor -> level of this run.")
    logging: LoggingConfig = Field(default_factory=LoggingConfig, description="Trackers (not in the run id).")
    label: str | None = Field(None, description="The variant's display name in figures (variant `label:`).")
    # Added after run ids existed: left out of the run id when unset.
    data: str | None = Field(None, description=(
        "The dataset id of a registered task's generated data once it was remade (rlpd/<body>/<level>-v1 and "
        "later; set by the planner): a run on other data is another run."))

    @property
    def run_id(self) -> str:
        """Hash of what determines the result: the resolved task, agent, budget and seed.

        The suite and variant names are labels and are left out, and so are the trackers (`logging`) and
        the budget's output-only fields (Budget.UNHASHED); a changed config is a new run.
        """
        payload = {
            "task": hashed_fields("task", self.task.model_dump(mode="json", exclude={"agent", "budget"})),
            "agent": hashed_fields("agent", self.agent.model_dump(mode="json")),
            "budget": hashed_fields("budget", self.budget.model_dump(mode="json")),
            "seed": self.seed,
            **({"data": self.data} if self.data is not None else {}),
        }
        blob = json.dumps(payload, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:12]


def hashed_fields(section: str, dumped: dict[str, Any]) -> dict[str, Any]:
    """`dumped` (an AgentConfig / Budget / TaskEntry model_dump) without the HASH_OMIT_AT_DEFAULT fields at their
    default and the LEGACY_VALUES fields at their legacy value."""
    model = {"agent": AgentConfig, "budget": Budget, "task": TaskEntry}[section]
    omit = {name for name in HASH_OMIT_AT_DEFAULT[section]
            if name in dumped and dumped[name] == model.model_fields[name].default}
    omit |= {name for name, value in LEGACY_VALUES.get(section, {}).items() if dumped.get(name, value) == value}
    if section == "agent" and not dumped.get("critic_weight_decay"):
        omit.add("weight_decay_mask")  # it changes nothing without weight decay: IQL, BC, most runs
    omit |= set(getattr(model, "UNHASHED", ()))  # output-only fields (videos): never in the run id
    return {k: v for k, v in dumped.items() if k not in omit}


# ---------------------------------------------------------------------------------------------------------
# YAML loading with file:line errors
# ---------------------------------------------------------------------------------------------------------

def load_suite(path: str | Path, overrides: list[str] | None = None) -> Suite:
    """Read a suite YAML, apply `--set key.path=value` overrides, validate. Errors name file:line."""
    path = Path(path)
    if not path.is_file():
        raise SuiteError(f"{path}: no such suite file", hint="see suites/ for examples, e.g. suites/quickstart.yaml")
    text = path.read_text()
    try:
        raw = yaml.safe_load(text)
        root = yaml.compose(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise SuiteError(f"{path}{line}: invalid YAML: {problem}") from None
    if not isinstance(raw, dict):
        raise SuiteError(f"{path}:1: a suite must be a mapping with at least `name` and `tasks`")
    set_keys = apply_overrides(raw, overrides or [])
    try:
        suite = Suite(**raw)
    except ValidationError as exc:
        raise SuiteError(_format_errors(exc, path, root, set_keys, Suite)) from None
    check_suite(suite, path, root)
    return suite


def apply_overrides(raw: dict[str, Any], overrides: list[str]) -> dict[tuple[str, ...], str]:
    """Apply `a.b.c=value` (value parsed as YAML) in place. Returns the override text per key path."""
    applied: dict[tuple[str, ...], str] = {}
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise SuiteError(f"--set {item!r}: expected KEY=VALUE, e.g. --set agent.utd=5")
        keys = tuple(k for k in key.strip().split("."))
        if keys[0] in ("agent", "budget") and len(keys) == 2:
            # Win over task- and variant-level fields too (see Suite.overrides).
            keys = ("overrides", *keys)
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            parsed = value
        node = raw
        for k in keys[:-1]:
            child = node.get(k)
            if child is None:
                child = node[k] = {}
            if not isinstance(child, dict):
                raise SuiteError(f"--set {item!r}: {k!r} is not a mapping in this suite")
            node = child
        node[keys[-1]] = parsed
        applied[keys] = item
    return applied


def check_suite(suite: Suite, path: Path, root: yaml.Node | None) -> None:
    """Checks that need more than field types: task names exist, every variant resolves."""
    known = task_names()
    for i, entry in enumerate(suite.tasks):
        if entry.is_custom:
            continue  # its env and dataset are checked when the run is prepared (runner.ensure_datasets)
        if entry.name not in known:
            close = difflib.get_close_matches(entry.name, known, n=3, cutoff=0.5)
            hint = (f"did you mean {', '.join(close)}?" if close else "run `rlpd tasks` to list them") + \
                " (or give `env:` and `dataset:` for your own task)"
            line = _line_of(root, ("tasks", i))
            raise SuiteError(f"{path}{line}: tasks[{i}]: unknown task {entry.name!r}", hint=hint)
    for i, entry in enumerate(suite.tasks):
        try:
            resolve_budget(suite, entry)
        except ValidationError as exc:
            raise SuiteError(_resolve_error(exc, suite, i, None, path, root, "budget"),
                             hint=_field_hint(exc, Budget)) from None
        for variant, fields in suite.variants.items():
            try:
                agent = resolve_agent([suite.agent, entry.agent], split_variant(fields)[0], suite.overrides.agent)
            except ValidationError as exc:
                raise SuiteError(_resolve_error(exc, suite, i, variant, path, root, "agent"),
                                 hint=_field_hint(exc, AgentConfig)) from None
            try:
                own = variant_budget(fields)
            except SuiteError as exc:
                raise SuiteError(f"{path}{_line_of(root, ('variants', variant, 'budget'))}: variant {variant!r}: "
                                 f"{exc.message}", hint=exc.hint) from None
            try:
                resolve_budget(suite, entry, agent, own)
            except ValidationError as exc:
                raise SuiteError(_resolve_error(exc, suite, i, variant, path, root, "budget"),
                                 hint=_field_hint(exc, Budget)) from None
            if (agent.pretrains or agent.offline_only) and entry.is_custom and not entry.dataset:
                raise SuiteError(f"{path}{_line_of(root, ('tasks', i))}: tasks[{i}]: variant {variant!r} "
                                 f"(algo {agent.algo}) learns from offline data, but task {entry.name!r} has no "
                                 "dataset", hint="give `dataset:` for this task, or leave this variant out")
            _check_encoder(agent, suite, i, variant, path, root)


def _check_encoder(agent: AgentConfig, suite: Suite, i: int, variant: str, path: Path, root: yaml.Node | None) -> None:
    """An encoder needs pixel observations and pixels need an encoder: either mismatch cannot train."""
    entry = suite.tasks[i]
    pixels = task_uses_pixels(entry)
    if pixels == (agent.encoder != "none"):
        return
    field = "encoder" if _set_in_layers("encoder", suite, i, variant) else "preset"
    where = _where(field, suite, i, variant, path, root)
    if pixels:
        message = f"agent.encoder (task {entry.name!r}, variant {variant!r}): pixel observations need an encoder"
        hint = "set agent.encoder: d4pg (or preset: dmc_pixels)"
    else:
        message = (f"agent.encoder (task {entry.name!r}, variant {variant!r}): encoder {agent.encoder!r} needs pixel "
                   f"observations, but this task observes state")
        hint = "use encoder: none for state tasks, or pixels: true with env: dmc:DOMAIN-TASK"
    if field == "preset" and not _set_in_layers("preset", suite, i, variant):
        where = f"{path}{_line_of(root, ('tasks', i))}"
    raise SuiteError(f"{where}: {message}", hint=hint)


def _set_in_layers(field: str, suite: Suite, i: int, variant: str) -> bool:
    entry = suite.tasks[i]
    return any(field in layer for layer in (suite.overrides.agent, suite.variants[variant], entry.agent, suite.agent))


def resolve_budget(suite: Suite, entry: TaskEntry, agent: AgentConfig | None = None,
                   variant: dict[str, Any] | None = None) -> Budget:
    """The task's budget, with a variant's own `budget:` fields (`variant_budget`) over it; with `agent`,
    pretrain_steps is 0 unless the algo pre-trains and warmup_steps None unless it is wsrl (others ignore them)."""
    budget = Budget(**{**suite.budget.model_dump(), **entry.budget, **(variant or {}), **suite.overrides.budget})
    if agent is not None and not agent.pretrains:
        budget = budget.model_copy(update={"pretrain_steps": 0, "pretrain_eval_every": None})
    if agent is not None and agent.algo != "wsrl":
        budget = budget.model_copy(update={"warmup_steps": None})
    return budget


def split_variant(fields: dict[str, Any]) -> tuple[dict[str, Any], str | None]:
    """A variant's (agent fields, display label): `label:` names the variant in figures, e.g. "Prior SoTA";
    its `budget:` mapping is not an agent field either (`variant_budget`)."""
    fields = dict(fields or {})
    label = fields.pop("label", None)
    fields.pop("budget", None)
    return fields, (None if label is None else str(label))


def variant_budget(fields: dict[str, Any]) -> dict[str, Any]:
    """A variant's own budget fields (its `budget:` mapping; {} when it has none)."""
    budget = (fields or {}).get("budget") or {}
    if not isinstance(budget, dict):
        raise SuiteError(f"a variant's budget: must be a mapping of budget fields, got {budget!r}",
                         hint="e.g. budget: {warmup_steps: 0}")
    return budget


def _resolve_error(exc: ValidationError, suite: Suite, task_index: int, variant: str | None, path: Path,
                   root: yaml.Node | None, section: Literal["agent", "budget"]) -> str:
    """Point an agent/budget error at the layer that set the offending field."""
    entry = suite.tasks[task_index]
    model = AgentConfig if section == "agent" else Budget
    overrides = getattr(suite.overrides, section)
    lines = []
    for err in exc.errors():
        field = str(err["loc"][0]) if err["loc"] else ""
        if field in overrides:
            where = f"--set {section}.{field}={overrides[field]}"
        elif variant is not None and section == "budget" and field in (suite.variants[variant].get("budget") or {}):
            where = f"{path}{_line_of(root, ('variants', variant, 'budget', field))}"
        elif variant is not None and field in suite.variants[variant]:
            where = f"{path}{_line_of(root, ('variants', variant, field))}"
        elif field in getattr(entry, section):
            where = f"{path}{_line_of(root, ('tasks', task_index, section, field))}"
        elif section == "agent" and field in suite.agent:
            where = f"{path}{_line_of(root, ('agent', field))}"
        elif section == "budget" and field in suite.budget.model_fields_set:
            where = f"{path}{_line_of(root, ('budget', field))}"
        else:
            where = f"{path}{_line_of(root, ('variants', variant) if variant else ('tasks', task_index))}"
        label = f"{section}.{field}" if field else section
        context = f"task {entry.name!r}" + (f", variant {variant!r}" if variant is not None else "")
        lines.append(f"{where}: {label} ({context}): {_error_text(err, model)}")
    return "\n".join(lines)


def _where(field: str, suite: Suite, task_index: int, variant: str, path: Path, root: yaml.Node | None) -> str:
    """'file:line' (or '--set ...') of the layer that set an agent/budget field."""
    entry = suite.tasks[task_index]
    if field in suite.overrides.agent or field in suite.overrides.budget:
        return f"--set {field}={suite.overrides.agent.get(field, suite.overrides.budget.get(field))}"
    if field in suite.variants[variant]:
        return f"{path}{_line_of(root, ('variants', variant, field))}"
    if field in entry.agent or field in entry.budget:
        section = "agent" if field in entry.agent else "budget"
        return f"{path}{_line_of(root, ('tasks', task_index, section, field))}"
    if field in suite.agent:
        return f"{path}{_line_of(root, ('agent', field))}"
    return f"{path}{_line_of(root, ('variants', variant))}"


def _format_errors(exc: ValidationError, path: Path, root: yaml.Node | None,
                   set_keys: dict[tuple[str, ...], str], model: type[BaseModel]) -> str:
    lines = []
    for err in exc.errors():
        loc = tuple(str(p) for p in err["loc"])
        source = next((txt for keys, txt in set_keys.items() if loc[: len(keys)] == keys), None)
        where = f"--set {source}" if source else f"{path}{_line_of(root, err['loc'])}"
        lines.append(f"{where}: {'.'.join(loc) or '(top level)'}: {_error_text(err)}")
    return "\n".join(lines)


def _error_text(err: dict[str, Any], model: type[BaseModel] | None = None) -> str:
    """One error's message; an unknown key gets a close match or the list of keys valid where it stands.

    `model` is the model the key was validated against when `loc` alone cannot say (agent and budget
    fields resolved outside the suite, e.g. from `--set agent.X=...`).
    """
    loc = err["loc"]
    if err["type"] == "extra_forbidden" and loc:
        key = str(loc[-1])
        choices = list(model.model_fields) if model is not None and len(loc) == 1 else _allowed_keys(loc)
        close = difflib.get_close_matches(key, choices, n=1, cutoff=0.6)
        suggestion = f"; did you mean {close[0]!r}?" if close else f"; allowed keys: {', '.join(sorted(choices))}"
        return f"unknown key {key!r}{suggestion}"
    text = err["msg"]
    if "input" in err and err["type"] not in ("missing",) and not isinstance(err["input"], dict | list):
        text += f" (got {err['input']!r})"
    return text


def _allowed_keys(loc: tuple[Any, ...]) -> list[str]:
    """Field names valid at the parent of `loc`, for a close-match suggestion."""
    parent = tuple(str(p) for p in loc[:-1] if not isinstance(p, int))
    table: dict[tuple[str, ...], type[BaseModel]] = {
        (): Suite, ("budget",): Budget, ("launcher",): LauncherConfig, ("tasks",): TaskEntry,
    }
    model = table.get(parent)
    if model is None:
        model = AgentConfig
    return list(model.model_fields)


def _field_hint(exc: ValidationError, model: type[BaseModel] = AgentConfig) -> str | None:
    """Where to read the valid fields, for an unknown key (the message already names a close match)."""
    where = "`rlpd config` for every agent field" if model is AgentConfig else "the suite format in the README"
    if any(err["type"] == "extra_forbidden" for err in exc.errors()):
        return f"see {where}"
    return None


def _line_of(root: yaml.Node | None, loc: tuple[Any, ...]) -> str:
    """':LINE' of the deepest YAML node along `loc` (1-based), or '' when unknown."""
    node = root
    found = node
    for part in loc:
        if isinstance(node, yaml.MappingNode):
            match = next((v for k, v in node.value if str(k.value) == str(part)), None)
            if match is None:
                # An unknown key: point at the key itself.
                key = next((k for k, _ in node.value if str(k.value) == str(part)), None)
                found = key or found
                break
            node = found = match
        elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) and part < len(node.value):
            node = found = node.value[part]
        else:
            break
    if found is None:
        return ""
    return f":{found.start_mark.line + 1}"


def agent_field_docs() -> list[tuple[str, str, str]]:
    """(name, default, description) of every AgentConfig field, for `rlpd config`."""
    rows = []
    for name, field in AgentConfig.model_fields.items():
        rows.append((name, repr(field.default), field.description or ""))
    return rows
