"""The recording's direct column builders give exactly the Arrow data of Rerun's own ``Archetype.columns``."""
from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr

from pr_sim.io.recording.columns import ARROW_ORIGINS, ARROW_VECTORS, scalars_column, transform_columns, vectors_column


def _same(ours: list, theirs) -> None:
    theirs = list(theirs)
    assert [str(c.component_descriptor()) for c in ours] == [str(c.component_descriptor()) for c in theirs]
    for a, b in zip(ours, theirs):
        x, y = a.as_arrow_array(), b.as_arrow_array()
        assert x.type == y.type
        assert np.array_equal(x.offsets.to_numpy(), y.offsets.to_numpy())
        assert _bits(x) == _bits(y)  # every value bit for bit (NaN where NaN)


def _bits(a) -> bytes:
    while hasattr(a, "flatten") and not pa.types.is_primitive(a.type):
        a = a.flatten()
    assert a.null_count == 0
    return a.to_numpy(zero_copy_only=False).tobytes()


@pytest.mark.parametrize("shape", [(1,), (7,), (7, 1), (7, 3), (1000, 4)])
def test_scalars_column_is_rerun_s(shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(1)
    v = rng.normal(size=shape)
    v.flat[::5] = np.nan
    _same([scalars_column(v)], rr.Scalars.columns(scalars=v))


def test_scalars_column_of_a_strided_view_is_rerun_s() -> None:
    v = np.arange(60.0).reshape(20, 3)[:, 1]  # not contiguous
    _same([scalars_column(v)], rr.Scalars.columns(scalars=v))


def test_transform_and_arrow_columns_are_rerun_s() -> None:
    rng = np.random.default_rng(2)
    pos, quat = rng.normal(size=(50, 3)), rng.normal(size=(50, 4))
    _same(transform_columns(pos.astype(np.float32), quat.astype(np.float32)),
          rr.Transform3D.columns(translation=pos.astype(np.float32), quaternion=quat.astype(np.float32)))
    _same(transform_columns(pos.astype(np.float32)), rr.Transform3D.columns(translation=pos.astype(np.float32)))
    o, v = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    _same([vectors_column(ARROW_VECTORS, v), vectors_column(ARROW_ORIGINS, o)],
          rr.Arrows3D.columns(origins=o.astype(np.float32), vectors=v.astype(np.float32)))


def test_a_changed_value_is_seen() -> None:
    """The comparison above can fail: one value one float32 step off differs."""
    v = np.linspace(0.0, 1.0, 12, dtype=np.float32).reshape(4, 3)
    w = v.copy()
    w[2, 1] = np.nextafter(w[2, 1], np.float32(2.0))
    assert _bits(vectors_column(ARROW_VECTORS, v).as_arrow_array()) != \
        _bits(vectors_column(ARROW_VECTORS, w).as_arrow_array())


def test_a_run_s_recording_has_the_data_rerun_s_own_columns_give(tmp_path, monkeypatch) -> None:
    """A whole run recorded with the direct builders and with Rerun's ``Archetype.columns``: the same
    logged data, entity by entity and column by column; one changed sample is caught."""
    import pr_sim
    import pr_sim.io.recording.plots as plots
    import pr_sim.io.recording.stream as stream
    from pr_sim.bench.rrd_compare import differences
    from pr_sim.experiment.record import record_runs

    run = pr_sim.run("flat-turn", duration=1.5)
    record_runs([run], tmp_path / "direct.rrd")
    monkeypatch.setattr(plots, "scalars_column", lambda v: rr.Scalars.columns(scalars=v)._columns[0])
    monkeypatch.setattr(stream, "transform_columns", lambda tr, q=None: rr.Transform3D.columns(
        translation=tr, quaternion=q) if q is not None else rr.Transform3D.columns(translation=tr))
    monkeypatch.setattr(stream, "vectors_column", lambda d, v: rr.Arrows3D.columns(
        **{("vectors" if d == ARROW_VECTORS else "origins"): v.astype(np.float32)})._columns[0])
    record_runs([run], tmp_path / "rerun.rrd")
    assert differences(tmp_path / "direct.rrd", tmp_path / "rerun.rrd") == []
    run.trace["roll"][700] = np.nextafter(run.trace["roll"][700], 1.0)
    record_runs([run], tmp_path / "changed.rrd")
    assert differences(tmp_path / "rerun.rrd", tmp_path / "changed.rrd") != []
