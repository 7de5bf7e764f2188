"""Component columns for ``send_columns`` built straight from numpy arrays (views, int32 offsets).

Rerun's ``Archetype.columns(...)`` converts its input through the archetype's
converters (a flattening copy, float partition sizes cast to int32, a list
array per component). These builders make the same Arrow data, one entry per
time stamp, from arrays that are already of the right type: a 16 s run's
plots and poses are sent with one copy fewer and without the per-call
converter overhead. The .rrd's content is the same (``tests/test_recording_columns.py``).
"""
from __future__ import annotations

import numpy as np
import pyarrow as pa
import rerun as rr


class ArrowBatch:
    """A ready Arrow array as a component batch (``rr.ComponentColumn`` takes it without conversion)."""

    __slots__ = ("_array", "_descriptor")

    def __init__(self, descriptor: rr.ComponentDescriptor, array: pa.Array) -> None:
        self._descriptor, self._array = descriptor, array

    def component_descriptor(self) -> rr.ComponentDescriptor:
        return self._descriptor

    def as_arrow_array(self) -> pa.Array:
        return self._array


SCALARS = rr.Scalars.descriptor_scalars()
TRANSLATION = rr.Transform3D.descriptor_translation()
QUATERNION = rr.Transform3D.descriptor_quaternion()
ARROW_ORIGINS = rr.Arrows3D.descriptor_origins()
ARROW_VECTORS = rr.Arrows3D.descriptor_vectors()


def _offsets(rows: int, per_row: int) -> np.ndarray:
    return np.arange(0, rows * per_row + 1, per_row, dtype=np.int32)


def scalars_column(values: np.ndarray) -> rr.ComponentColumn:
    """``rr.Scalars.columns(scalars=values)`` for (T,) or (T, n) float64 ``values``: n scalars per time stamp."""
    n = 1 if values.ndim == 1 else values.shape[1]
    flat = pa.array(np.ascontiguousarray(values, dtype=np.float64).reshape(-1), type=pa.float64())
    return rr.ComponentColumn(SCALARS, ArrowBatch(SCALARS, flat), offsets=_offsets(len(values), n))


def vectors_column(descriptor: rr.ComponentDescriptor, values: np.ndarray) -> rr.ComponentColumn:
    """One float32 fixed-size vector (a translation, quaternion, origin...) per time stamp from (T, n) ``values``.

    The Arrow type is Rerun's: ``fixed_size_list<item: float not null>[n]``, one per row.
    """
    rows, n = values.shape
    flat = pa.array(np.ascontiguousarray(values, dtype=np.float32).reshape(-1), type=pa.float32())
    typ = pa.list_(pa.field("item", pa.float32(), nullable=False), n)
    return rr.ComponentColumn(descriptor, ArrowBatch(descriptor, pa.FixedSizeListArray.from_arrays(flat, type=typ)),
                              offsets=_offsets(rows, 1))


def transform_columns(translation: np.ndarray, quaternion: np.ndarray | None = None) -> list[rr.ComponentColumn]:
    """``rr.Transform3D.columns(translation=..., quaternion=...)``: (T, 3) and (T, 4) x, y, z, w float32."""
    cols = [vectors_column(TRANSLATION, translation)]
    if quaternion is not None:
        cols.append(vectors_column(QUATERNION, quaternion))
    return cols
