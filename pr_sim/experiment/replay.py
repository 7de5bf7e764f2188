"""Repeating a run from its own output folder: read metrics.json back, rebuild the inputs, compare traces.

Everything the run needs is taken from ``metrics.json``: the scenario file
need not exist any more (nor be unchanged). Relative paths of a model or a
controller file are resolved against the folder the first run was started
from (``cwd`` in metrics.json).
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from pr_sim.errors import InputError


def load_record(d: Path) -> dict[str, Any]:
    """``d/metrics.json`` as a dict; :class:`InputError` if it is missing, unreadable or not a pr-sim run."""
    path = d / "metrics.json"
    from pr_sim.paths import is_dir, probe

    if not is_dir(d, "run folder"):
        raise InputError(f"run folder not found: {d}")
    if probe(path, "run folder") is None or not path.is_file():
        variants = sorted(str(v) for v in d.iterdir() if (v / "metrics.json").is_file())
        if variants:
            raise InputError(f"{d} is a --compare folder: replay one of its variants: {', '.join(variants)}")
        raise InputError(f"{d} holds no metrics.json: not the output folder of a `pr-sim run`")
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path} is not valid JSON: {exc}") from None
    if not isinstance(rec, dict):
        raise InputError(f"{path} is not a pr-sim metrics.json")
    missing = [k for k in ("scenario", "params", "disturbances", "version", "mujoco_version") if k not in rec]
    if missing or not isinstance(rec.get("params"), dict):
        raise InputError(f"{path} lacks {', '.join(missing) or 'params'}: not written by `pr-sim run` "
                         "(or by a version too old to repeat)")
    return rec


def _absolute(key: str, value: str, cwd: Path | None) -> str:
    """A relative model path, or the FILE of a FILE.py:CLASS controller, made absolute against ``cwd``."""
    from pr_sim.userfile import is_file_ref

    if not value or cwd is None:
        return value
    if key == "model":
        return value if Path(value).is_absolute() else str(cwd / value)
    if is_file_ref(value):
        file, _, cls = value.rpartition(":")
        return f"{file if Path(file).is_absolute() else cwd / file}:{cls}"
    return value  # a built-in controller's name


ADDED_LATER = ("isolate", "follow_guard_decel")
"""Parameters newer than some metrics.json files; their default repeats the old run."""


def common_rows(old: dict[str, np.ndarray], new: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], int]:
    """``new`` cut to the rows of ``old`` (an interrupted run is compared over the steps it has)."""
    n = len(next(iter(old.values()))) if old else 0
    return {k: np.asarray(v)[:n] for k, v in new.items()}, n


def replay_inputs(rec: dict[str, Any], d: Path):
    """The :class:`Scenario` and the typed parameters that repeat the run recorded in ``rec``."""
    from pr_sim.sim.disturbances import validate
    from pr_sim.experiment.params import PARAMS
    from pr_sim.experiment.scenario import SCENARIO_DIR, Scenario, load

    where = f"{d / 'metrics.json'}"
    cwd = Path(rec["cwd"]) if isinstance(rec.get("cwd"), str) else None
    missing = [k for k in PARAMS if k not in rec["params"] and k not in ADDED_LATER]
    if missing:
        raise InputError(f"{where} lacks parameter(s) {', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}: "
                         "cannot repeat the run (a default would not be the value it ran with)")
    params: dict[str, Any] = {}
    for k, v in rec["params"].items():
        if v is None and k in PARAMS and PARAMS[k].type is float:
            v = math.nan  # NaN is stored as null
        if k in ("model", "controller", "roll_controller") and isinstance(v, str):
            v = _absolute(k, v, cwd)
        params[k] = v
    name = str(rec["scenario"])
    path = Path(rec.get("scenario_path") or SCENARIO_DIR / f"{name}.toml")
    bounds = rec.get("bounds")
    if bounds is None:  # written before bounds were stored: take them from the scenario file if it is there
        try:
            bounds = load(str(path)).bounds
        except InputError:
            bounds = {}
    if not isinstance(bounds, dict) or not isinstance(rec["disturbances"], list):
        raise InputError(f"{where}: 'bounds' or 'disturbances' is malformed")
    try:
        dist = validate(rec["disturbances"], where)
    except (AttributeError, TypeError):
        raise InputError(f"{where}: 'disturbances' is malformed") from None
    terrain = rec.get("terrain", [])
    if not isinstance(terrain, list):
        raise InputError(f"{where}: 'terrain' is malformed")
    payload = rec.get("payload", [])
    if not isinstance(payload, list):
        raise InputError(f"{where}: 'payload' is malformed")
    person = rec.get("person")
    if "person" not in rec:  # written before the person was stored: take it from the scenario file if it is there
        try:
            person = load(str(path)).person
        except InputError:
            person = None
    if person is not None and not isinstance(person, dict):
        raise InputError(f"{where}: 'person' is malformed")
    sc = Scenario(name, str(rec.get("scenario_description") or ""), {}, dist, bounds, path, person=person,
                  terrain=terrain, payload=[{k: v for k, v in e.items() if v is not None} for e in payload])
    return sc, params


def version_warnings(rec: dict[str, Any]) -> list[str]:
    """One line per version that differs from the one that wrote ``rec``."""
    import mujoco

    from pr_sim import __version__

    now = {"version": ("pr-sim", __version__), "mujoco_version": ("MuJoCo", mujoco.__version__),
           "numpy_version": ("NumPy", np.__version__)}
    out = []
    for key, (what, version) in now.items():
        if key in rec and rec[key] != version:
            out.append(f"the run was made with {what} {rec[key]}, this is {what} {version}: "
                       "the trace may differ")
    return out


def file_warnings(rec: dict[str, Any]) -> list[str]:
    """One line per model or controller file that is missing or changed since the run."""
    out = []
    files = rec.get("input_files")
    if not isinstance(files, dict):
        return out
    for role, info in files.items():
        if role == "scenario" or not isinstance(info, dict) or not info.get("path"):
            continue  # the scenario's content is taken from metrics.json
        p = Path(info["path"])
        try:
            digest = hashlib.sha256(p.read_bytes()).hexdigest()
        except OSError:
            out.append(f"{role.replace('_', ' ')} file {p} is missing now")
            continue
        if info.get("sha256") and digest != info["sha256"]:
            out.append(f"{role.replace('_', ' ')} file {p} has changed since the run: the trace may differ")
    return out


def compare_traces(old: dict[str, np.ndarray], new: dict[str, np.ndarray]) -> list[str]:
    """Differences between two traces, bit for bit (empty if identical)."""
    diffs: list[str] = []
    if list(old) != list(new):
        only_old = sorted(set(old) - set(new))
        only_new = sorted(set(new) - set(old))
        diffs.append(f"columns differ (only before: {', '.join(only_old) or '-'}; only now: "
                     f"{', '.join(only_new) or '-'}; or their order)")
    t_old = np.asarray(old.get("t", []), dtype=np.float64)
    for c in old:
        if c not in new:
            continue
        a = np.ascontiguousarray(old[c], dtype=np.float64)
        b = np.ascontiguousarray(new[c], dtype=np.float64)
        if a.shape != b.shape:
            diffs.append(f"column {c}: {len(a)} rows before, {len(b)} now")
            continue
        ne = a.view(np.uint64) != b.view(np.uint64)
        if ne.any():
            i = int(np.argmax(ne))
            t = f" (t = {t_old[i]:.3f} s)" if i < len(t_old) else ""
            with np.errstate(invalid="ignore"):
                dmax = float(np.nanmax(np.abs(a - b))) if np.isfinite(a - b).any() else math.nan
            diffs.append(f"column {c}: {int(ne.sum())} of {len(a)} values differ, first at row {i}{t}: "
                         f"{a[i]!r} before, {b[i]!r} now (max |difference| {dmax:.3g})")
    return diffs
