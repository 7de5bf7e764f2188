"""The closed loop's physics calls alone, compiled (the bench's floor figure; see :func:`pr_sim.bench.bare.loop_physics`)."""
from __future__ import annotations

from numba import njit

from pr_sim.sim.compiled.capi import mj_forwardSkip, mj_objectAcceleration, mj_step, mj_step1, mj_step2
from pr_sim.sim.compiled.kernel import OBJ_BODY, STAGE_VEL


@njit(cache=True, nogil=True)
def replay_split(mp, dp, controls, ctrl, acc6, n_sub, upper):  # noqa: ANN001, ANN201
    """Replay ``controls`` through the loop's physics calls (no sensors, controllers or record)."""
    for k in range(controls.shape[0]):
        ctrl[:] = controls[k]
        mj_objectAcceleration(mp, dp, OBJ_BODY, upper, acc6.ctypes.data, 0)
        mj_step2(mp, dp)
        for _ in range(n_sub - 1):
            mj_step(mp, dp)
        mj_step1(mp, dp)
        mj_forwardSkip(mp, dp, STAGE_VEL, 0)
