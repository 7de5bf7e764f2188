"""MuJoCo's C functions and numpy's BLAS, callable from a numba kernel, and where MjData keeps two fields.

The kernels call ``mj_step1``, ``mj_step2``, ``mj_step``, ``mj_forwardSkip``
and ``mj_objectAcceleration`` of the ``libmujoco`` that the ``mujoco``
bindings loaded, and ``cblas_dgemv`` of the OpenBLAS that numpy uses for
``np.dot`` (the same function, hence the same rounding: a hand-written dot
product drifts by one rounding step). Both libraries are loaded with
llvmlite's ``load_library_permanently`` and the functions are declared as
``numba.types.ExternalFunction``: symbols resolved when the machine code is
loaded, so the compiled kernels can be cached across processes (ctypes
pointers would be baked in as constants and prevent it).

Pointers (``MjModel._address``, ``MjData._address``, array addresses) pass
as ``intp``. :func:`layout` finds where ``mjData`` keeps ``ncon`` and the
contact array (not exposed as arrays by the bindings) by probing a scratch
model, and checks the answer on the run's own data before a kernel reads it.
"""
from __future__ import annotations

import ctypes
import glob
import os
from dataclasses import dataclass
from functools import cache

import mujoco
import numpy as np

from pr_sim.sim.compiled import cache as _cache  # noqa: F401  (sets NUMBA_CACHE_DIR before numba is imported)

import llvmlite.binding as _llb
from numba import types

CBLAS_ROW_MAJOR, CBLAS_NO_TRANS = 101, 111


class Unsupported(RuntimeError):
    """The compiled path cannot run here (its reason goes into the run's record)."""


def _library(folder: str, pattern: str) -> str:
    found = sorted(glob.glob(os.path.join(folder, pattern)))
    if not found:
        raise Unsupported(f"no {pattern} in {folder}")
    return found[0]


def _numpy_blas() -> tuple[str, str]:
    """(path, cblas_dgemv symbol) of the BLAS numpy's ``np.dot`` calls."""
    libs = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs")
    for pattern, sym in (("libscipy_openblas64_*.so*", "scipy_cblas_dgemv64_"),
                         ("libscipy_openblas*.so*", "scipy_cblas_dgemv"),
                         ("libopenblas*.so*", "cblas_dgemv")):
        paths = sorted(glob.glob(os.path.join(libs, pattern)))
        if paths:
            return paths[0], sym
    raise Unsupported("numpy's bundled OpenBLAS was not found (np.dot's rounding cannot be matched)")


MUJOCO_LIB = _library(os.path.dirname(mujoco.__file__), "libmujoco.so*")
BLAS_LIB, DGEMV = _numpy_blas()
_llb.load_library_permanently(MUJOCO_LIB)
_llb.load_library_permanently(BLAS_LIB)

_P, _I = types.intp, types.int32
mj_step = types.ExternalFunction("mj_step", types.void(_P, _P))
mj_step1 = types.ExternalFunction("mj_step1", types.void(_P, _P))
mj_step2 = types.ExternalFunction("mj_step2", types.void(_P, _P))
mj_forwardSkip = types.ExternalFunction("mj_forwardSkip", types.void(_P, _P, _I, _I))
mj_objectAcceleration = types.ExternalFunction("mj_objectAcceleration", types.void(_P, _P, _I, _I, _P, _I))
_BI = types.int64 if DGEMV.endswith("64_") else types.int32
cblas_dgemv = types.ExternalFunction(DGEMV, types.void(types.int32, types.int32, _BI, _BI, types.float64, _P, _BI,
                                                       _P, _BI, types.float64, _P, _BI))


def load_numba_registries() -> None:
    """Load numba's CPU implementations without its start-up import of SciPy (about 0.4 s).

    numba imports ``scipy.linalg.cython_blas`` once, only to set a flag that picks a plain loop over BLAS in
    ``np.correlate`` / ``np.convolve``; our kernels call numpy's own ``dgemv`` instead. While the registries
    load, that import fails fast; afterwards it works as usual (a user's kernel calling ``np.dot`` still gets
    SciPy's BLAS when it compiles). When SciPy is already imported nothing is changed.
    """
    import sys

    from numba.core.registry import cpu_target

    key = "scipy.linalg.cython_blas"
    stub = key not in sys.modules and "scipy.linalg" not in sys.modules
    if stub:
        sys.modules[key] = None  # type: ignore[assignment]
    try:
        cpu_target.target_context.refresh()
    finally:
        if stub and sys.modules.get(key, 0) is None:
            del sys.modules[key]


@dataclass(frozen=True)
class Layout:
    """Byte offsets in ``mjData`` and ``mjContact`` (this MuJoCo build)."""

    ncon: int
    """``int ncon`` in mjData."""
    contact: int
    """``mjContact* contact`` in mjData."""
    contact_size: int
    """sizeof(mjContact)."""
    geom1: int
    geom2: int
    """``geom1``, ``geom2`` in mjContact."""


_PROBE = ('<mujoco><worldbody><geom type="plane" size="5 5 .1"/><body pos="0 0 .1"><freejoint/>'
          '<geom type="box" size=".1 .1 .1"/></body></worldbody></mujoco>')
_PROBES_MORE = (  # other contact counts: a sphere on the plane (1), two boxes (8)
    '<mujoco><worldbody><geom type="plane" size="5 5 .1"/><body pos="0 0 .1"><freejoint/>'
    '<geom type="sphere" size=".1"/></body></worldbody></mujoco>',
    '<mujoco><worldbody><geom type="plane" size="5 5 .1"/><body pos="0 0 .1"><freejoint/>'
    '<geom type="box" size=".1 .1 .1"/></body><body pos="1 0 .1"><freejoint/><geom type="box" size=".1 .1 .1"/>'
    '</body></worldbody></mujoco>')


def _ints(addr: int, nbytes: int) -> np.ndarray:
    return np.frombuffer(ctypes.string_at(addr, nbytes), dtype=np.int32)


@cache
def layout() -> Layout:
    """Find ``ncon`` and ``contact`` in mjData by probing a box resting on a plane, then lifted off it, and two more
    scenes with other contact counts: the one int32 word that reads each data's own ``ncon`` in all of them (one
    resting / lifted pair alone can leave two candidates, or pick a word past the struct that happens to read 4 then 0:
    measured once, in a long test session)."""
    m = mujoco.MjModel.from_xml_string(_PROBE)
    d = mujoco.MjData(m)
    warn = d.warning.number.ctypes.data - d._address
    span = (warn + 8192) // 8 * 8  # the sizes follow the diagnostics (warnings, timers)
    mujoco.mj_forward(m, d)
    n_on = d.ncon
    c = d.contact
    base = int(c.dist.ctypes.data)  # dist is mjContact's first field
    size = int(c.geom1.strides[0])
    g1, g2 = int(c.geom1.ctypes.data) - base, int(c.geom2.ctypes.data) - base
    words = np.frombuffer(ctypes.string_at(d._address, span), dtype=np.uint64)
    match = _ints(d._address, span) == n_on
    d.qpos[2] = 2.0
    mujoco.mj_forward(m, d)
    match &= _ints(d._address, span) == d.ncon
    counts = [n_on, d.ncon]
    keep = [(m, d)]
    for xml in _PROBES_MORE:
        mk = mujoco.MjModel.from_xml_string(xml)
        dk = mujoco.MjData(mk)
        mujoco.mj_forward(mk, dk)
        match &= _ints(dk._address, span) == dk.ncon
        counts.append(dk.ncon)
        keep.append((mk, dk))
    cand = [i for i in np.nonzero(match)[0] if i * 4 > warn]
    if n_on < 1 or counts[1] != 0 or len(set(counts)) < 4 or len(cand) != 1:
        raise Unsupported("could not locate mjData.ncon in this MuJoCo build")
    ncon = int(cand[0]) * 4
    after = [int(i) * 8 for i in np.nonzero(words == base)[0] if int(i) * 8 > ncon]
    if not after:
        raise Unsupported("could not locate mjData.contact in this MuJoCo build")
    return Layout(ncon, after[0], size, g1, g2)


def check_layout(d: mujoco.MjData, lay: Layout) -> None:
    """Refuse a layout that does not read back this data's ``ncon`` (a different struct)."""
    if int(_ints(d._address + lay.ncon, 4)[0]) != d.ncon:
        raise Unsupported("mjData.ncon read back wrong on this run's data")


def data_views(m: mujoco.MjModel, d: mujoco.MjData, lay: Layout) -> tuple[np.ndarray, np.ndarray]:
    """(ncon as an int32[1] view, the contact array as an int32 view over the arena)."""
    ncon = np.ctypeslib.as_array((ctypes.c_int32 * 1).from_address(d._address + lay.ncon))
    ptr = int(np.ctypeslib.as_array((ctypes.c_uint64 * 1).from_address(d._address + lay.contact))[0])
    n_bytes = max(lay.contact_size, int(m.narena))  # contacts live in the arena
    return ncon, np.ctypeslib.as_array((ctypes.c_int32 * (n_bytes // 4)).from_address(ptr))
