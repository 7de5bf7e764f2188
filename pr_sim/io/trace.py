"""A run's trace: one row per control step (1 kHz), named columns as numpy arrays (SI units)."""
from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np


class Trace(Mapping[str, np.ndarray]):
    """Columns by name (``trace["roll"]``), in the order they are written to ``trace.parquet``.

    ``to_arrow()`` gives a :class:`pyarrow.Table`, ``to_pandas()`` a
    :class:`pandas.DataFrame` (pandas must be installed).
    """

    def __init__(self, columns: Mapping[str, np.ndarray]) -> None:
        self._cols = dict(columns)

    def __getitem__(self, name: str) -> np.ndarray:
        return self._cols[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._cols)

    def __len__(self) -> int:
        return len(self._cols)

    @property
    def rows(self) -> int:
        """Number of control steps."""
        return len(next(iter(self._cols.values()))) if self._cols else 0

    def __repr__(self) -> str:
        return f"Trace({self.rows} rows x {len(self)} columns: {', '.join(list(self)[:8])}, ...)"

    def to_arrow(self, metadata: Mapping[str, str] | None = None) -> Any:
        """The trace as a :class:`pyarrow.Table` of float64 columns."""
        import pyarrow as pa

        # Arrays made from the columns' buffers: the same table as pa.table(dict of ndarrays), without
        # pyarrow's check for masked arrays, which imports numpy.ma (about 40 ms of a run's start-up).
        table = pa.table({k: _float64_array(pa, v) for k, v in self._cols.items()})
        if metadata:
            table = table.replace_schema_metadata({k.encode(): v.encode() for k, v in metadata.items()})
        return table

    def to_pandas(self) -> Any:
        """The trace as a :class:`pandas.DataFrame` (needs pandas: ``pip install pandas``)."""
        try:
            import pandas  # noqa: F401
        except ImportError:
            from pr_sim.errors import InputError

            raise InputError("Trace.to_pandas needs pandas: pip install pandas") from None
        return self.to_arrow().to_pandas()


def _float64_array(pa: Any, values: Any) -> Any:
    """``values`` as a pyarrow float64 array without nulls (sharing the memory of a contiguous float64 column)."""
    a = np.ascontiguousarray(values, dtype=np.float64)
    if a.ndim != 1:
        return pa.array(a)
    return pa.Array.from_buffers(pa.float64(), len(a), [None, pa.py_buffer(a)])


def parquet_writer(columns: Mapping[str, np.ndarray], metadata: Mapping[str, str] | None = None):
    """A ``write(path)`` function that writes ``columns`` as a zstd-compressed Parquet file."""
    import pyarrow.parquet as pq

    table = Trace(columns).to_arrow(metadata)
    return lambda p: pq.write_table(table, p, compression="zstd")


def read_parquet(path: Path) -> Trace:
    """A ``trace.parquet`` read back."""
    import pyarrow.parquet as pq

    t = pq.read_table(path)
    return Trace({name: t.column(name).to_numpy() for name in t.column_names})
