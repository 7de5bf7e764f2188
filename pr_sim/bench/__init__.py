"""`pr-sim bench`: the closed loop against the physics limit, start-up time and a profile.

Three rows, measured in one process on one scenario (flat-turn by default),
each on a fresh :class:`~pr_sim.experiment.assembly.Simulation` from
:func:`pr_sim.experiment.runner.prepare` per repetition:

* **bare physics**: ``mujoco.mj_step`` on the same compiled model from the
  same initial state, for the same number of control steps times physics
  substeps, no Python controller. The controls are the ones the closed loop
  applied (captured in an untimed warm-up run), replayed open loop, so the
  physics sees the same trajectory and contacts (checked: the replay ends in
  the closed loop's final state). This is the limit.
* **closed loop**: :meth:`Simulation.run` (sensors, controllers, loop
  bookkeeping, physics) plus :func:`pr_sim.sim.truth.trace_columns` plus
  :func:`pr_sim.experiment.metrics.compute` (:func:`pr_sim.experiment.runner.finish`), no output.
* **closed loop + recording**: the same plus the Rerun recording
  (:func:`pr_sim.experiment.record.record_runs`) into a temporary folder.

Each row: microseconds per control step, real-time factor (simulated s per
wall s) and ratio to bare physics; the median over the repetitions with the
min-max and interquartile spread. Separately: start-up (fresh ``python -c
"import ..."`` subprocesses, and :func:`~pr_sim.experiment.runner.prepare` split into
its parts) and, with ``profile=True``, where the closed loop's time goes,
measured by timing wrappers installed around each block of an ordinary run
(sensors, the Fig. 4 blocks, actuator limits, every MuJoCo call), with the
wrappers' own cost calibrated and subtracted.

Modules, one job each (import them directly; this package imports nothing):

* :mod:`pr_sim.bench.run`: :func:`~pr_sim.bench.run.run_bench`, which ties the others together;
* :mod:`pr_sim.bench.timing`: the rows' statistics (spread over repetitions), machine info;
* :mod:`pr_sim.bench.bare`: capture of a run's controls, and their bare ``mj_step`` / ``mujoco.rollout`` replay;
* :mod:`pr_sim.bench.startup`: the start-up probes (fresh interpreters, ``prepare()`` parts);
* :mod:`pr_sim.bench.profile`: the per-block attribution profile and the cProfile table;
* :mod:`pr_sim.bench.instrument`: the timing wrappers and temporary patches those use;
* :mod:`pr_sim.bench.report`: :func:`~pr_sim.bench.report.format_report`, the text tables.
"""
