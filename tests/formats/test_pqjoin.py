"""Row groups encoded apart and joined: the same file as one sequential Parquet writer."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from mmid.formats.pqjoin import JoinedParquetFile
from mmid.ingest.store import EVENT_SCHEMA, IMU_SCHEMA, encode_row_group, parquet_options


def _tables(schema, sizes, seed=0):
    rng = np.random.default_rng(seed)
    tables, t0 = [], 0
    for n in sizes:
        cols = {}
        for f in schema:
            if f.name in ("t", "t_record"):
                cols[f.name] = t0 + np.cumsum(rng.integers(0, 50, n))
            elif pa.types.is_floating(f.type):
                cols[f.name] = rng.normal(size=n)
            else:
                cols[f.name] = rng.integers(0, 1280 if f.type == pa.uint16() else 2, n)
        t0 = int(cols["t"][-1]) + 1
        tables.append(pa.table({k: pa.array(v, f.type) for (k, v), f in
                                zip(cols.items(), schema, strict=True)}, schema=schema))
    return tables


@pytest.mark.parametrize("schema", [EVENT_SCHEMA, IMU_SCHEMA], ids=["events", "imu"])
def test_joined_file_is_the_sequential_writers_file(tmp_path, schema):
    # more than 15 row groups: the footer's row-group list takes its long form
    tables = _tables(schema, [1000, 70_000, 1, 5000] + [300] * 14)
    opts = parquet_options(schema, 1)
    with pq.ParquetWriter(tmp_path / "ref.parquet", schema, **opts) as w:
        for t in tables:
            w.write_table(t, row_group_size=len(t))
    joined = JoinedParquetFile(tmp_path / "joined.parquet")
    for t in tables:
        joined.append(memoryview(encode_row_group(t, opts)))
    joined.close()
    assert (tmp_path / "joined.parquet").read_bytes() == (tmp_path / "ref.parquet").read_bytes()
    meta = pq.read_metadata(tmp_path / "joined.parquet")
    assert meta.num_row_groups == len(tables) and meta.num_rows == sum(map(len, tables))
    assert pq.read_table(tmp_path / "joined.parquet").equals(pa.concat_tables(tables))
