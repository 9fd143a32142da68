"""Arrow <-> numpy for the pipeline's own columns, without pyarrow's pandas path.

pyarrow converts to and from numpy (``to_numpy``, ``pa.array``, ``pa.table`` of numpy
arrays) through its pandas-compatible machinery, whose first use in a process imports pandas:
0.25-0.5 CPU-s, paid by every stage of every recording (six processes each), while the
columns the pipeline writes and reads are fixed-width numbers without nulls, whose Arrow
buffers numpy can view as they are. ``pq.read_table`` likewise goes through pyarrow.dataset,
which imports pandas too; a single file needs only ``ParquetFile``.

Anything else (booleans, nulls, strings other than through ``strings``, nested types) goes
through pyarrow's own conversion, and imports pandas as that does. The reader-side API
(``mmid.dataset``) keeps pyarrow's calls: it runs in its users' processes, not once per stage.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq


def _fixed_width(typ: pa.DataType) -> bool:
    return pa.types.is_integer(typ) or pa.types.is_floating(typ)


def to_numpy(col: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """A column as numpy: a read-only view of a single null-free numeric chunk, else a copy."""
    chunks = col.chunks if isinstance(col, pa.ChunkedArray) else [col]
    if not _fixed_width(col.type) or any(c.null_count for c in chunks):
        return col.to_numpy(zero_copy_only=False)
    dtype = np.dtype(col.type.to_pandas_dtype())
    views = [np.frombuffer(c.buffers()[1], dtype, count=len(c), offset=c.offset * dtype.itemsize)
             for c in chunks]
    if len(views) == 1:
        views[0].flags.writeable = False  # Arrow's memory: immutable, whoever else holds it
        return views[0]
    return np.concatenate(views) if views else np.empty(0, dtype)


def from_numpy(values: np.ndarray | Sequence, typ: pa.DataType | None = None) -> pa.Array:
    """A numeric numpy column as an Arrow array, over the same memory where no cast is needed.

    Cast to ``typ`` first where one is given; as with ``pa.array``, a cast that changes a value
    (out of range, a fraction to an integer, an integer a float cannot hold) is a ValueError;
    a float cast to a narrower float rounds.
    """
    if typ is not None and not _fixed_width(typ):
        return pa.array(values, typ)
    src = np.asarray(values)
    if src.ndim != 1 or src.dtype.kind not in "iuf":
        return pa.array(src, typ)
    with np.errstate(all="ignore"):  # a lossy cast is reported below, not warned about
        v = np.ascontiguousarray(src, dtype=np.dtype(typ.to_pandas_dtype()) if typ else None)
        # numpy counts int64 -> float64 as safe; pa.array refuses what it cannot hold
        widening = src.dtype.kind in "iu" and v.dtype.kind in "iu" \
            and np.can_cast(src.dtype, v.dtype, "safe")
        lossy = (v.dtype != src.dtype and not widening
                 and not (src.dtype.kind == "f" and v.dtype.kind == "f")
                 and not np.array_equal(v.astype(src.dtype), src))
    if lossy:
        raise ValueError(f"{src.dtype} values do not fit {typ}")
    return pa.Array.from_buffers(typ or pa.from_numpy_dtype(v.dtype), len(v),
                                 [None, pa.py_buffer(v)])


def strings(values: Sequence[str]) -> pa.Array:
    """A string column from Python strings."""
    data = [s.encode() for s in values]
    offsets = np.zeros(len(data) + 1, np.int32)
    np.cumsum([len(b) for b in data], out=offsets[1:])
    return pa.Array.from_buffers(pa.string(), len(data),
                                 [None, pa.py_buffer(offsets), pa.py_buffer(b"".join(data))])


def table(columns: Mapping[str, np.ndarray | pa.Array], schema: pa.Schema | None = None
          ) -> pa.Table:
    """A table of numpy (or Arrow) columns, in ``schema``'s order and types where one is given."""
    def arr(c: np.ndarray | pa.Array, typ: pa.DataType | None = None) -> pa.Array:
        return c if isinstance(c, pa.Array) else from_numpy(c, typ)

    if schema is None:
        return pa.Table.from_arrays([arr(c) for c in columns.values()], names=list(columns))
    if set(columns) != set(schema.names):
        raise ValueError(f"columns {sorted(columns)} are not the schema's {schema.names}")
    return pa.Table.from_arrays([arr(columns[f.name], f.type) for f in schema], schema=schema)


def read_parquet(path: str | Path, columns: Sequence[str] | None = None) -> pa.Table:
    """One Parquet file as a table (``pq.read_table`` without the dataset layer).

    A column that is not in the file is a ValueError, as with ``read_table`` (``ParquetFile``
    alone would leave it out quietly).
    """
    with pq.ParquetFile(path) as f:
        if columns is not None:
            missing = [c for c in columns if c not in f.schema_arrow.names]
            if missing:
                raise ValueError(f"no column(s) {', '.join(missing)} (the file has "
                                 f"{', '.join(f.schema_arrow.names)})")
            columns = list(columns)
        return f.read(columns=columns)
