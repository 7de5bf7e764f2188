"""The follow-oracle diagnostic (pr_sim/bench/follow_oracle.py; docs/follow.md, "The scan's pitch, and what the
person's track costs"): the same follower with the person's true state in place of its track.

Bad input is refused with one line and exit 2 before anything runs. On a fast stop-and-go walk the person's true
state lowers the following error: what the track costs is measurable, and the oracle is not the tracker.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from pr_sim.bench import follow_oracle as O

WALK = {"start": [1.0, 0.0], "waypoints": [[7.0, 0.0], [12.0, 0.0]], "speed": 1.6, "corner_radius": 0.5,
        "pauses": [{"at": 0, "duration": 2.0}]}
"""A person who walks 6 m at 1.6 m/s, stops for 2 s and walks 5 m on (two starts and two stops at 0.8 m/s^2)."""


def _study(tmp_path: Path, person: dict | None = WALK, follower: str = "leg-tracker-plan") -> Path:
    run = tmp_path / "study" / "run-00000"
    run.mkdir(parents=True)
    params = {"duration": 16.0, "seed": 3, "follower": follower, "wip_feedforward": True, "wip_coriolis": True,
              "preview": True, "follow_distance": 1.0}
    (run / "metrics.json").write_text(json.dumps({"params": params, "person": person}))
    return run.parent


@pytest.mark.parametrize("argv, message", [
    (["/no/such/study"], "has no run-*/metrics.json"),
    (["{study}", "--set", "nope=1"], "expected KEY=VALUE with KEY a FollowerParams field"),
    (["{study}", "--oracle-set", "lead=fast"], "the value is not a number"),
    (["{study}", "--every", "0"], "--every and --workers must be at least 1"),
])
def test_bad_input_is_one_line_exit_2(tmp_path: Path, capsys, argv: list[str], message: str) -> None:
    study = _study(tmp_path)
    assert O.main([a.replace("{study}", str(study)) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_a_study_without_person_paths_is_refused(tmp_path: Path, capsys) -> None:
    assert O.main([str(_study(tmp_path, person=None))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a follow-envelope run" in err[0], err


def test_the_persons_true_state_lowers_the_following_error(tmp_path: Path) -> None:
    """The tracker lags each start and stop by its estimate of the person's speed and acceleration; with the true
    state the same follower keeps the issue's 0.15 m rms and comes within 0.7 of the tracker's error."""
    study = _study(tmp_path)
    name, speed, tracker, oracle = O._one((str(study / "run-00000"), "run-00000", {}, {}))
    assert speed == 1.6 and tracker["status"] == oracle["status"] and str(oracle["status"]).endswith(("ok", "OK"))
    assert oracle["follow_error_rms"] <= 0.15
    assert oracle["follow_error_rms"] <= 0.7 * tracker["follow_error_rms"], (oracle, tracker)
    assert oracle["min_person_distance"] >= 0.5 and oracle["min_support_margin"] >= 0.5


def test_the_replay_walks_the_persons_own_timing() -> None:
    """A run's whole [person] table reaches the replay: one speed per leg and the person's accelerations walk the
    same path with the same timing (the person at 1.6 m/s, 0.6 m/s on the leg after the stop, 1.2 m/s^2)."""
    import tomllib

    import numpy as np

    from pr_sim.sim.person import build_path, validate

    person = {**WALK, "speed": [1.6, 0.6], "accel": 1.2, "turn_accel": 1.5}
    m = {"params": {"duration": 16.0, "follower": "leg-tracker-plan", "wip_feedforward": True, "wip_coriolis": True,
                    "preview": True, "follow_distance": 1.0}, "person": person}
    replayed = build_path(validate(tomllib.loads(O._scenario(m))["person"], "replay"))
    walked = build_path(validate(person, "run"))
    assert np.array_equal(replayed.T, walked.T) and np.array_equal(replayed.speed, walked.speed)
    assert float(np.max(replayed.speed[replayed.x > 7.5])) == pytest.approx(0.6)
    assert O._top_speed(person) == 1.6
