"""Whether two .rrd files hold the same logged data: ``python -m pr_sim.bench.rrd_compare A.rrd B.rrd``.

Per (entity, static or temporal, component column): the rows' ``sim_time``
stamps and values, sorted by time, hashed. Chunk boundaries, row ids, the
order of chunks and the blueprint (random ids) are left out. Exit 0 when
every column is the same, 1 otherwise (the differing columns are listed).
"""
from __future__ import annotations

import hashlib
import sys
from collections import defaultdict
from pathlib import Path


def content(path: Path | str) -> dict[tuple[str, bool, str], str]:
    """``{(entity, is_static, column): digest}`` of a recording's data."""
    import pyarrow as pa
    import rerun as rr

    by: dict[tuple[str, bool], list[pa.RecordBatch]] = defaultdict(list)
    for chunk in rr.chunk.RrdReader(str(path)).stream().collect().stream():
        by[(chunk.entity_path, chunk.is_static)].append(chunk.to_record_batch())
    out: dict[tuple[str, bool, str], str] = {}
    for (entity, static), batches in by.items():
        for col in sorted({n for b in batches for n in b.schema.names}):
            if "RowId" in col or col == "row_id" or col.startswith("rerun.controls"):
                continue
            rows: list[tuple[int, str]] = []
            for b in batches:
                if col not in b.schema.names:
                    continue
                vals = b.column(col).to_pylist()
                ts = (b.column("sim_time").cast(pa.int64()).to_pylist() if "sim_time" in b.schema.names
                      else [-1] * len(vals))
                rows += [(-1 if t is None else t, repr(v)) for t, v in zip(ts, vals) if v is not None]
            rows.sort(key=lambda r: r[0])
            out[(entity, static, col)] = hashlib.sha256(repr(rows).encode()).hexdigest()
    return out


def differences(a: Path | str, b: Path | str) -> list[tuple[str, bool, str]]:
    """The columns whose data differ (or exist in one file only)."""
    ca, cb = content(a), content(b)
    return sorted(k for k in set(ca) | set(cb) if ca.get(k) != cb.get(k))


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python -m pr_sim.bench.rrd_compare A.rrd B.rrd", file=sys.stderr)
        return 2
    diff = differences(*argv)
    for d in diff:
        print(f"differs: {d}")
    print("same logged data" if not diff else f"{len(diff)} column(s) differ")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
