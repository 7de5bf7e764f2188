"""``run_bench()``: the warm-up, the repetitions of the three rows, start-up and the profile, as one result."""
from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pr_sim.bench.bare import bare_physics, capture_controls, controls_from_torques, physics_substeps, rollout_physics
from pr_sim.bench.timing import ROWS, make_row, machine_info, per_step_us, spread, timed

if TYPE_CHECKING:
    from pr_sim.experiment.runner import Run


@dataclass
class Replay:
    """What the warm-up gives the bare-physics row: the controls to replay and the state to end in."""

    controls: np.ndarray
    exact: bool
    """True if the controls are those the loop wrote (captured), False if rebuilt from the torques."""
    final_qpos: np.ndarray
    steps: int
    sim_s: float


@dataclass
class Samples:
    """Wall times [s] over the repetitions."""

    rows: dict[str, list[float]] = field(default_factory=lambda: {r: [] for r in ROWS})
    loop_only: list[float] = field(default_factory=list)
    recording_only: list[float] = field(default_factory=list)
    rollout: list[float] = field(default_factory=list)
    replay_deviation: float = 0.0


def warm_up(scenario: str, ov: dict[str, Any]) -> Replay:
    """One untimed closed loop, capturing the controls it applied, and one untimed recording."""
    from pr_sim.experiment.record import record_runs
    from pr_sim.experiment.runner import finish, prepare

    def closed_loop() -> Run:
        """prepare() and finish(): what ``pr-sim run`` simulates, without writing."""
        sc, params, sim = prepare(scenario, ov)
        return finish(sc, ov, params, sim)

    run, controls = capture_controls(closed_loop)
    sim = run.sim
    exact = controls is not None
    if controls is None:
        controls = controls_from_torques(sim, run.result.tau)
    steps = run.result.n
    with tempfile.TemporaryDirectory(prefix="pr-sim-bench-") as tmp:
        record_runs([run], Path(tmp) / "warmup.rrd")
    return Replay(controls, exact, sim.data.qpos.copy(), steps, steps * sim.config.control_dt)


def repetition(scenario: str, ov: dict[str, Any], replay: Replay, rrd: Path, out: Samples) -> None:
    """One measurement of each row (and of the rollout), added to ``out``."""
    from pr_sim.experiment.record import record_runs
    from pr_sim.experiment.runner import finish, prepare

    _, _, s = prepare(scenario, ov)
    out.rows[ROWS[0]].append(bare_physics(s, replay.controls))
    out.replay_deviation = max(out.replay_deviation, float(np.max(np.abs(s.data.qpos - replay.final_qpos))))
    _, _, s = prepare(scenario, ov)
    w = rollout_physics(s, replay.controls)
    if w is not None:
        out.rollout.append(w)

    sc, params, s = prepare(scenario, ov)
    r, wall = timed(lambda: finish(sc, ov, params, s))
    out.rows[ROWS[1]].append(wall)
    out.loop_only.append(r.wall_s)
    del r

    sc, params, s = prepare(scenario, ov)
    r, wall = timed(lambda: finish(sc, ov, params, s))
    t1 = time.perf_counter()
    record_runs([r], rrd)
    rec = time.perf_counter() - t1
    out.rows[ROWS[2]].append(wall + rec)
    out.recording_only.append(rec)
    rrd.unlink(missing_ok=True)


def rows(samples: Samples, replay: Replay) -> list[dict[str, Any]]:
    """The three rows of the result."""
    steps, sim_s, walls = replay.steps, replay.sim_s, samples.rows
    bare = spread(walls[ROWS[0]])
    return [
        make_row(ROWS[0], walls[ROWS[0]], steps, sim_s, None,
                 {"replay": "captured controls" if replay.exact else "controls from torques",
                  "replay_max_qpos_deviation": samples.replay_deviation}),
        make_row(ROWS[1], walls[ROWS[1]], steps, sim_s, bare,
                 {"loop_only_us_per_step": per_step_us(spread(samples.loop_only), steps)}),
        make_row(ROWS[2], walls[ROWS[2]], steps, sim_s, bare, {"recording_only_s": spread(samples.recording_only)}),
    ]


def run_bench(scenario: str = "flat-turn", repeat: int = 5, *, overrides: dict[str, Any] | None = None,
              profile: bool = False, startup: bool = True, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Measure the three rows (and start-up, and optionally the profile); return every figure."""
    from pr_sim.bench import profile as prof
    from pr_sim.bench.startup import prepare_parts, startup_imports
    from pr_sim.errors import InputError
    from pr_sim.experiment.runner import prepare

    if repeat < 1:
        raise InputError(f"--repeat must be >= 1, got {repeat}")
    ov = dict(overrides or {})
    say = log or (lambda s: None)
    machine = machine_info()
    # The first prepare() in this process (lazy imports of the controllers included); also validates.
    (sc, _, sim), first_prepare = timed(lambda: prepare(scenario, ov))
    say("warm-up: closed loop (capturing the controls) and a recording")
    replay = warm_up(scenario, ov)
    samples = Samples()
    with tempfile.TemporaryDirectory(prefix="pr-sim-bench-") as tmp:
        for i in range(repeat):
            say(f"repetition {i + 1}/{repeat}")
            repetition(scenario, ov, replay, Path(tmp) / f"run{i}.rrd", samples)
    bare = spread(samples.rows[ROWS[0]])
    out: dict[str, Any] = {
        "scenario": sc.name, "overrides": ov, "repeat": repeat, "control_steps": replay.steps,
        "physics_substeps": physics_substeps(sim), "physics_timestep_s": float(sim.model.opt.timestep),
        "sim_time_s": replay.sim_s, "rows": rows(samples, replay),
        "bare_rollout": (make_row("bare physics in C (mujoco.rollout)", samples.rollout, replay.steps,
                                  replay.sim_s, bare) if samples.rollout else None),
        "machine": machine,
    }
    say("start-up: prepare() parts")
    out["startup"] = {"first_prepare_s": first_prepare, "prepare": prepare_parts(scenario, ov, repeat)}
    if startup:
        say("start-up: fresh interpreters")
        out["startup"]["subprocess"] = startup_imports(repeat)
    if profile:
        say("profile: instrumented closed loop")
        out["profile"] = prof.profile_loop(scenario, ov, repeat)
        say("profile: cProfile")
        out["cprofile"] = prof.cprofile_loop(scenario, ov)
    out["machine"]["load_average_end"] = machine_info()["load_average"]
    return out
