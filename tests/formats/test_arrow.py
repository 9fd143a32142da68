"""mmid.formats.arrow: numpy <-> Arrow for the pipeline's columns, the same as pyarrow's, no pandas."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from mmid.formats import arrow


def test_columns_round_trip_as_pyarrow_converts_them(tmp_path):
    cols = {"t": np.arange(10, dtype=np.int64) * 7, "x": np.arange(10, dtype=np.uint16),
            "v": np.linspace(0, 1, 10)}
    t = arrow.table(cols)
    assert t.equals(pa.table(cols))
    schema = pa.schema([("x", pa.uint16()), ("t", pa.int64()), ("v", pa.float32())])
    typed = arrow.table(cols, schema)  # schema order, cast to its types
    assert typed.schema == schema and typed.equals(pa.table(cols, schema=schema))
    pq.write_table(pa.concat_tables([t, t]), tmp_path / "a.parquet", row_group_size=4)
    back = pq.read_table(tmp_path / "a.parquet")
    for name, want in cols.items():
        col = back.column(name)
        assert col.num_chunks > 1
        np.testing.assert_array_equal(arrow.to_numpy(col), np.r_[want, want])
        np.testing.assert_array_equal(arrow.to_numpy(col.slice(3, 9)), np.r_[want, want][3:12])
    one = arrow.to_numpy(t.column("t"))
    assert not one.flags.writeable  # a view of Arrow's memory, as pyarrow's own is


def test_what_is_not_a_plain_number_goes_through_pyarrow():
    arr = pa.array([True, False, True])
    np.testing.assert_array_equal(arrow.to_numpy(arr), [True, False, True])
    with_null = pa.array([1, None, 3])
    np.testing.assert_array_equal(arrow.to_numpy(with_null), [1, np.nan, 3])
    s = arrow.strings(["a", "héllo", ""])
    s.validate(full=True)
    assert s.to_pylist() == ["a", "héllo", ""]


def test_a_cast_that_changes_a_value_is_refused():
    assert arrow.from_numpy(np.array([1, 300]), pa.uint16()).to_pylist() == [1, 300]
    assert arrow.from_numpy(np.array([2.0, 3.0]), pa.int64()).to_pylist() == [2, 3]
    for bad in (np.array([1, 70000]), np.array([-1]), np.array([1.5]), np.array([np.nan])):
        with pytest.raises(ValueError, match="do not fit"):
            arrow.from_numpy(bad, pa.uint16())
    with pytest.raises(ValueError, match="do not fit"):
        arrow.from_numpy(np.array([2**53 + 1]), pa.float64())
    assert arrow.from_numpy(np.array([0.1]), pa.float32()).to_pylist() == [pa.scalar(
        0.1, pa.float32()).as_py()]  # floats round, as pa.array rounds them
    with pytest.raises(ValueError, match="not the schema's"):
        arrow.table({"a": np.arange(2)}, pa.schema([("b", pa.int64())]))


def test_read_parquet_names_a_missing_column(tmp_path):
    pq.write_table(pa.table({"t": np.arange(3)}), tmp_path / "a.parquet")
    assert arrow.read_parquet(tmp_path / "a.parquet", ["t"]).column_names == ["t"]
    with pytest.raises(ValueError, match="no column.* x .*has t"):
        arrow.read_parquet(tmp_path / "a.parquet", ["t", "x"])


def test_no_pandas_is_imported(tmp_path):
    """The reason the module exists: pyarrow's conversions import pandas (0.25-0.5 CPU-s)."""
    code = f"""
import sys
import numpy as np, pyarrow.parquet as pq
from mmid.formats import arrow
t = arrow.table({{"t": np.arange(5), "f": arrow.strings(["a"] * 5)}})
pq.write_table(t, {str(tmp_path / "a.parquet")!r})
arrow.to_numpy(arrow.read_parquet({str(tmp_path / "a.parquet")!r}, ["t"]).column("t"))
assert "pandas" not in sys.modules, "pandas was imported"
"""
    subprocess.run([sys.executable, "-c", code], check=True)
