"""``isolate = true``: the controller in a worker process gives the same run, bit for bit, and leaves nothing behind.

Also a follow run: the follower reads ``Measurements.scan`` (and the ground
caster's ``Measurements.ground``), which must cross to the worker as they
change in place in-process.

Also prints the isolation's cost per control step (the figure docs/errors.md
reports); nothing is asserted about speed.
"""
from __future__ import annotations

import subprocess
import time

import numpy as np
import pytest

from pr_sim.errors import InputError
from pr_sim.experiment.runner import execute


def _timed(**ov):
    t0 = time.perf_counter()
    run = execute("flat-turn", {"duration": 4.0, **ov}, from_text=False)
    return run, time.perf_counter() - t0


def test_isolated_run_is_bit_identical_to_the_in_process_run():
    plain, _ = _timed()
    iso, _ = _timed(isolate=True)
    assert iso.metrics["status"] == plain.metrics["status"] == "ok"
    assert list(iso.trace) == list(plain.trace)  # the probe signals (roll_ref, a_d, ...) come back too
    for name in plain.trace:
        assert np.array_equal(plain.trace[name], iso.trace[name], equal_nan=True), name
    # cost per step: loop wall time of each, same run (printed, not asserted)
    n = plain.result.n
    print(f"\nisolation cost: {(iso.wall_s - plain.wall_s) / n * 1e6:.1f} us per control step "
          f"(flat-turn 4 s: in-process {plain.wall_s / n * 1e6:.1f} us/step, isolated {iso.wall_s / n * 1e6:.1f} us/step)")


def test_isolated_follow_run_follows_and_is_bit_identical():
    # the follower reads the laser scan (and, with leg-tracker-kerb, the ground caster's casts) and fills its
    # own preview: isolated, the robot must follow the person exactly as in-process (it stood still when the
    # scans did not cross to the worker: follow_error_rms 5.6 m on the full run)
    ov = {"duration": 6.0, "follower": "leg-tracker-kerb", "ground_ranger": True}
    plain = execute("follow-u-turn", ov, from_text=False)
    iso = execute("follow-u-turn", {**ov, "isolate": True}, from_text=False)
    assert iso.metrics["status"] == plain.metrics["status"] == "ok"
    for key in ("follow_error_rms", "min_person_distance", "person_lost_time"):
        assert iso.metrics[key] == pytest.approx(plain.metrics[key], abs=1e-12, rel=0), key
    assert iso.metrics["follow_error_rms"] <= 0.15
    assert iso.metrics["min_person_distance"] >= 0.5
    assert np.max(iso.trace["track_x"]) > 2.0  # the track (from the scans) moved with the person
    assert list(iso.trace) == list(plain.trace)
    for name in plain.trace:
        assert np.array_equal(plain.trace[name], iso.trace[name], equal_nan=True), name


def test_isolated_worker_is_gone_after_the_run():
    run, _ = _timed(isolate=True, duration=0.05)
    proc = run.sim.controller._proc
    assert proc.poll() is not None  # ended with the run (finish), not left until the interpreter exits
    out = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True)
    assert out.stdout.strip() == ""


def test_python_objects_cannot_be_isolated():
    class Zero:
        def reset(self, robot): pass

        def update(self, meas, ref, out): pass

    with pytest.raises(InputError, match="isolate = true runs controllers named by text"):
        execute("stand-still", {"isolate": True, "controller": Zero()}, from_text=False)


def test_a_broken_controller_file_is_refused_before_the_run(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import no_such_module_for_pr_sim\n")
    with pytest.raises(InputError, match="isolated controller: controller file .* failed to import: "
                                         "ModuleNotFoundError"):
        execute("stand-still", {"isolate": True, "controller": f"{bad}:X"}, from_text=False)
