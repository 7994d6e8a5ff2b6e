"""`rlpd doctor`: can this machine run the quickstart, and what is missing? One check per line.

Each check is `ok`, `warn` (an optional feature is unavailable: an extra not installed, no GPU, no
headless GL for videos and pixel suites) or `fail` (the quickstart cannot run: a required package, JAX,
MuJoCo physics, an unwritable dataset store). `rlpd doctor` exits 1 when a check fails, else 0.

The MuJoCo GL check renders a frame the way pixel tasks do (dm_control's `Physics.render`, with the
MUJOCO_GL backend runs use), in a subprocess: a broken GL driver can abort the process that tries it.

Each check imports what it probes (jax, mujoco, the task registry, specs and plan) inside itself: a broken
package then fails its own line, not the whole command. The Python API (`api.doctor`) calls this module,
never the other way: what the checks use lies below both (`specs.load_suite`, `plan.plan_suite`, `preflight`).
"""

from __future__ import annotations

import importlib
import importlib.metadata as metadata
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from rlpd_cli.agents.xla_flags import COMPILE_CACHE_ENV, compile_cache_dir
from rlpd_cli.data.store import d4rl_dirs, datasets_root
from rlpd_cli.plan import plan_suite
from rlpd_cli.preflight import data_needs
from rlpd_cli.specs import load_suite
from rlpd_cli.tasks.registry import get_task

OK, WARN, FAIL = "ok", "warn", "fail"
GL_BACKENDS = ("egl", "osmesa", "glfw")
GL_TIMEOUT_S = 60.0
QUICKSTART_TASK = "pointmaze-medium"

# The optional extras of pyproject.toml: name -> (modules that must import, what it gives you).
EXTRAS: dict[str, tuple[tuple[str, ...], str]] = {
    "ray": (("ray",), "--backend ray"),
    "slurm": (("submitit",), "--backend slurm"),
    "wandb": (("wandb",), "--log wandb"),
    "tensorboard": (("tensorboardX",), "--log tensorboard"),
    "video": (("imageio", "imageio_ffmpeg"), "MP4 videos with --video; GIF without it"),
    "download": (("huggingface_hub",), "rlpd data download and --download: minari[hf]"),
}


@dataclass(frozen=True)
class Check:
    name: str
    status: str  # ok | warn | fail
    detail: str
    hint: str | None = None


def run_checks() -> list[Check]:
    """Every check, in the order a user would fix them; each one is isolated from the others' failures."""
    checks: list[Check] = []
    for probe in (check_python, check_packages, check_cpu, check_jax, check_cuda, check_physics, check_gl,
                  check_datasets, check_quickstart_data, check_compile_cache):
        try:
            checks.append(probe())
        except Exception as exc:  # noqa: BLE001 - a check that breaks is a failed check, not a traceback
            checks.append(Check(probe.__name__.removeprefix("check_"), FAIL, f"{type(exc).__name__}: {exc}"))
    checks += [check_extra(name) for name in EXTRAS]
    return checks


def check_python() -> Check:
    version = platform.python_version()
    ok = sys.version_info >= (3, 11)
    return Check("python", OK if ok else FAIL, f"{version} ({sys.executable})",
                 None if ok else "rlpd needs Python >= 3.11")


def check_packages() -> Check:
    """rlpd and its required dependencies, with versions, each against the range rlpd asks for."""
    try:
        rlpd_version = metadata.version("rlpd")
    except metadata.PackageNotFoundError:
        return Check("packages", FAIL, "rlpd is not installed as a package", "pip install -e . in the repository")
    try:
        from packaging.requirements import Requirement
    except ImportError:  # pragma: no cover - pip vendors packaging; without it, versions are only listed
        Requirement = None
    found, problems = [], []
    for text in metadata.requires("rlpd") or []:
        if Requirement is None:
            name, spec = text.split(";")[0].split(">")[0].split("<")[0].split("=")[0].strip(), None
        else:
            req = Requirement(text)
            if req.marker is not None:  # an extra's requirement: checked by the extras lines
                continue
            name, spec = req.name, req.specifier
        try:
            have = metadata.version(name)
        except metadata.PackageNotFoundError:
            problems.append(f"{name} missing")
            continue
        found.append(f"{name} {have}")
        if spec is not None and not spec.contains(have, prereleases=True):
            problems.append(f"{name} {have} is not {spec}")
    detail = f"rlpd {rlpd_version}; " + ", ".join(found)
    if problems:
        return Check("packages", FAIL, f"{'; '.join(problems)} ({detail})",
                     "pip install -e . (in the repository) installs the versions rlpd needs")
    return Check("packages", OK, detail)


def check_cpu() -> Check:
    model = platform.processor() or platform.machine()
    flags = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and model in ("", platform.machine(), "x86_64"):
                model = line.split(":", 1)[1].strip()
            if line.startswith("flags"):
                have = set(line.split(":", 1)[1].split())
                flags = ", ".join(f for f in ("avx2", "avx512f", "amx_tile") if f in have)
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return Check("cpu", OK, f"{model}, {cores} core(s) usable{f' ({flags})' if flags else ''}; "
                            f"default --workers {cores}")


def check_jax() -> Check:
    import jax

    devices = jax.devices()
    kinds: dict[str, int] = {}
    for d in devices:
        kinds[d.device_kind] = kinds.get(d.device_kind, 0) + 1
    listing = ", ".join(f"{n} x {kind}" for kind, n in kinds.items())
    return Check("jax", OK, f"jax {jax.__version__}, backend {jax.default_backend()}: {listing}")


def check_cuda() -> Check:
    """The `cuda` extra: a CUDA plugin for jaxlib, and whether JAX then sees a GPU."""
    plugin = next((d.metadata["Name"] for d in metadata.distributions()
                   if (d.metadata["Name"] or "").lower().startswith(("jax-cuda", "jax_cuda"))), None)
    import jax

    gpus = [d for d in jax.devices() if d.platform == "gpu"] if jax.default_backend() == "gpu" else []
    if gpus:
        return Check("cuda", OK, f"{plugin or 'CUDA'}: {len(gpus)} GPU(s), {gpus[0].device_kind}")
    if plugin:
        return Check("cuda", WARN, f"{plugin} is installed but JAX sees no GPU (backend {jax.default_backend()})",
                     "check the NVIDIA driver (nvidia-smi) and that the plugin matches jaxlib's version")
    return Check("cuda", WARN, "not installed: JAX runs on the CPU (the quickstart is sized for CPUs)",
                 "on an NVIDIA machine: pip install -e '.[cuda]'")


def check_physics() -> Check:
    """The quickstart's env steps (MuJoCo physics through gymnasium-robotics); no rendering needed."""
    import mujoco

    task = get_task(QUICKSTART_TASK)
    env = task.make_env(0)
    try:
        env.reset(seed=0)
        env.step(env.action_space.sample())
    finally:
        env.close()
    return Check("mujoco", OK, f"mujoco {mujoco.__version__}: the quickstart's {QUICKSTART_TASK} env steps")


_RENDER = """
import sys
from dm_control import mujoco
xml = ("<mujoco><worldbody><light pos='0 0 2'/><geom type='plane' size='1 1 .1'/>"
       "<geom type='sphere' size='.2' pos='0 0 .2' rgba='1 0 0 1'/></worldbody></mujoco>")
frame = mujoco.Physics.from_xml_string(xml).render(32, 32)
assert frame.shape == (32, 32, 3) and frame.max() > 0, "the frame is empty"
print(frame.shape[0], frame.shape[1], int(frame.max()))
"""


def render_frame(backend: str, timeout: float = GL_TIMEOUT_S) -> tuple[bool, str]:
    """Render one frame with MUJOCO_GL=backend in a fresh process: (rendered, why not)."""
    env = {**os.environ, "MUJOCO_GL": backend}
    if backend == "osmesa":
        env.setdefault("PYOPENGL_PLATFORM", "osmesa")
    try:
        done = subprocess.run([sys.executable, "-c", _RENDER], capture_output=True, text=True, timeout=timeout,
                              env=env)
    except subprocess.TimeoutExpired:
        return False, f"no frame within {timeout:.0f} s"
    if done.returncode == 0:
        return True, ""
    lines = [ln.strip() for ln in (done.stderr or done.stdout).strip().splitlines() if ln.strip()]
    return False, (lines[-1] if lines else f"exit code {done.returncode}")[:200]


def check_gl(render: Callable[[str], tuple[bool, str]] = render_frame) -> Check:
    """MuJoCo's GL backend (MUJOCO_GL, egl by default) renders a frame: what videos and pixel suites need."""
    backend = os.environ.get("MUJOCO_GL") or "egl"
    started = time.perf_counter()
    ok, why = render(backend)
    if ok:
        return Check("mujoco-gl", OK, f"MUJOCO_GL={backend} renders a frame ({time.perf_counter() - started:.1f} s)")
    works = next((b for b in GL_BACKENDS if b != backend and render(b)[0]), None)
    hint = (f"export MUJOCO_GL={works} (it renders here)" if works else
            "headless rendering needs EGL (Debian: apt-get install libegl1 libgl1) or OSMesa (libosmesa6, "
            "MUJOCO_GL=osmesa); with a display, MUJOCO_GL=glfw")
    return Check("mujoco-gl", WARN, f"MUJOCO_GL={backend} cannot render: {why}; videos (--video) and pixel suites "
                                    "need it, the quickstart does not", hint)


def _writable(path: Path) -> tuple[bool, Path]:
    """Whether a file can be created in `path`, or in the nearest folder above it that exists: tried, not
    guessed from permission bits (root passes those; a read-only mount does not)."""
    import tempfile

    probe = Path(path).expanduser()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        return False, probe
    try:
        with tempfile.TemporaryFile(dir=probe):
            return True, probe
    except OSError:
        return False, probe


def check_datasets() -> Check:
    """The Minari store (and the D4RL / V-D4RL roots): writable, and what is local."""
    root = datasets_root()
    writable, probe = _writable(root)
    local = sorted(m.parent.parent.relative_to(root).as_posix() for m in root.rglob("metadata.json")
                   if m.parent.name == "data" and ".rlpd-cache" not in m.parts) if root.is_dir() else []
    d4rl = [str(d) for d in d4rl_dirs() if d.is_dir()]
    vd4rl = os.environ.get("VD4RL_DIR")
    shown = ", ".join(local[:4]) + (f", +{len(local) - 4} more" if len(local) > 4 else "")
    detail = (f"Minari store {root} ({'writable' if writable else 'NOT writable'}; "
              f"{len(local)} dataset(s) local{': ' + shown if local else ''})"
              + (f"; D4RL files in {', '.join(d4rl)}" if d4rl else "")
              + (f"; VD4RL_DIR={vd4rl}{'' if Path(vd4rl).expanduser().is_dir() else ' (missing)'}" if vd4rl else ""))
    if not writable:
        return Check("datasets", FAIL, detail, f"{probe} is not writable: export MINARI_DATASETS_PATH=/a/writable/dir "
                                               "(generated and downloaded datasets go there)")
    return Check("datasets", OK, detail)


def check_quickstart_data() -> Check:
    """Where the quickstart's offline dataset stands (generated on its first run when missing)."""
    quickstart = Path(__file__).resolve().parent.parent / "suites" / "quickstart.yaml"
    if not quickstart.exists():
        return Check("quickstart-data", WARN, f"{quickstart} is not here (an installed, not a cloned, rlpd)")
    needs = data_needs(plan_suite(load_suite(quickstart), Path("results")))
    parts = [f"{n.task}: {n.dataset} {n.state}" for n in needs.values() if n.state != "not used"]
    return Check("quickstart-data", OK, "; ".join(parts) + " (no download needed)")


def check_compile_cache() -> Check:
    """JAX's persistent compilation cache (agents/xla_flags.py): where, writable, how much is in it."""
    user = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    path = Path(user) if user else compile_cache_dir()
    if path is None:
        return Check("compile-cache", WARN, f"off ({COMPILE_CACHE_ENV}=off): every run compiles its programs anew",
                     f"unset {COMPILE_CACHE_ENV} to cache them (5-9 s of a quickstart run on 2 cores)")
    writable, probe = _writable(path)
    files = [p for p in path.rglob("*") if p.is_file()] if path.is_dir() else []
    size = sum(p.stat().st_size for p in files) / 1e6
    detail = f"{path} ({'writable' if writable else 'NOT writable'}; {len(files)} file(s), {size:.0f} MB)"
    if not writable:
        return Check("compile-cache", WARN, detail + ": every run compiles anew",
                     f"{probe} is not writable: export {COMPILE_CACHE_ENV}=/a/writable/dir")
    return Check("compile-cache", OK, detail)


def check_extra(extra: str) -> Check:
    """An optional extra: its modules import (not only installed), with the version."""
    modules, gives = EXTRAS[extra]
    versions = []
    for module in modules:
        try:
            imported = importlib.import_module(module)
        except Exception as exc:  # noqa: BLE001 - a broken install fails its import in many ways
            why = "not installed" if isinstance(exc, ModuleNotFoundError) else f"{type(exc).__name__}: {exc}"
            return Check(f"extra:{extra}", WARN, f"{module} {why} (needed for {gives})",
                         f"pip install -e '.[{extra}]'")
        versions.append(f"{module} {getattr(imported, '__version__', '?')}")
    if extra == "video":
        import imageio_ffmpeg

        try:
            imageio_ffmpeg.get_ffmpeg_exe()
        except Exception as exc:  # noqa: BLE001
            return Check("extra:video", WARN, f"imageio-ffmpeg has no ffmpeg binary ({exc}); videos are GIFs",
                         "pip install --force-reinstall imageio-ffmpeg")
    return Check(f"extra:{extra}", OK, f"{', '.join(versions)} ({gives})")


def as_json(checks: list[Check]) -> dict:
    return {"ok": not any(c.status == FAIL for c in checks), "checks": [asdict(c) for c in checks]}
