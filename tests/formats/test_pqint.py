"""mmid's integer-column Parquet encoder: Arrow's own page bytes, read back exactly by pyarrow."""

from __future__ import annotations

import concurrent.futures as cf

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import zstandard

from mmid.formats import pqint, pqjoin
from mmid.formats.pqjoin import JoinedParquetFile
from mmid.ingest.store import EVENT_SCHEMA, TRIGGER_SCHEMA

RNG = np.random.default_rng(7)

# (Arrow type, values): full-range values make the deltas wrap and the widths reach 32 / 64
GENERATORS = {
    "int64 full range": (pa.int64(), lambda n: RNG.integers(-2**63, 2**63 - 1, n, dtype=np.int64)),
    "int64 times": (pa.int64(),
                    lambda n: 1_700_000_000_000_000 + np.cumsum(RNG.integers(0, 3, n))),
    "int64 descending": (pa.int64(), lambda n: -np.arange(n, dtype=np.int64) * 1000),
    "uint64 full range": (pa.uint64(), lambda n: RNG.integers(0, 2**64 - 1, n, dtype=np.uint64)),
    "int32 full range": (pa.int32(), lambda n: RNG.integers(-2**31, 2**31 - 1, n).astype(np.int32)),
    "uint32 full range": (pa.uint32(), lambda n: RNG.integers(0, 2**32, n).astype(np.uint32)),
    "uint16 coordinates": (pa.uint16(), lambda n: RNG.integers(0, 1280, n).astype(np.uint16)),
    "uint16 full range": (pa.uint16(), lambda n: RNG.integers(0, 2**16, n).astype(np.uint16)),
    "uint8 polarity": (pa.uint8(), lambda n: RNG.integers(0, 2, n).astype(np.uint8)),
    "uint8 constant": (pa.uint8(), lambda n: np.full(n, 3, np.uint8)),
    "int8 full range": (pa.int8(), lambda n: RNG.integers(-128, 128, n).astype(np.int8)),
}
SIZES = [1, 2, 3, 31, 32, 33, 64, 65, 127, 128, 129, 130, 255, 256, 257, 258, 1000, 5000]


def _arrow_page(values: np.ndarray, ty: pa.DataType) -> bytes:
    """The values bytes of the one uncompressed DELTA_BINARY_PACKED page pyarrow writes."""
    sink = pa.BufferOutputStream()
    schema = pa.schema([pa.field("c", ty, nullable=False)])  # no definition levels
    pq.write_table(pa.table([pa.array(values, ty)], schema=schema), sink, compression="none",
                   use_dictionary=False, column_encoding={"c": "DELTA_BINARY_PACKED"},
                   write_statistics=False, max_rows_per_page=1 << 30, data_page_size=1 << 30,
                   write_batch_size=1 << 30)
    data = sink.getvalue().to_pybytes()
    offset = pq.read_metadata(pa.BufferReader(data)).row_group(0).column(0).data_page_offset
    reader = pqjoin._Reader(data)
    reader.pos = offset
    header = dict((fid, v) for fid, _, v in reader.struct())
    assert header[1] == 0 and header[2] == header[3]  # one data page, stored as it is
    return data[reader.pos:reader.pos + header[3]]


def _encode(values: np.ndarray, wide: bool) -> bytes:
    out = np.empty(pqint.max_encoded_size(len(values)), np.uint8)
    return out[:pqint.dbp_encode(values, wide, out)].tobytes()


@pytest.mark.parametrize("kind", GENERATORS)
def test_pages_are_arrows_delta_binary_packed_bytes(kind):
    ty, gen = GENERATORS[kind]
    for n in SIZES:
        values = gen(n)
        assert _encode(values, ty.bit_width == 64) == _arrow_page(values, ty), (kind, n)


@pytest.mark.parametrize("wide", [True, False], ids=["int64", "int32"])
def test_widest_deltas_stay_within_the_bound(wide):
    # 0, max, -1 repeated: every delta is near +-max, so every miniblock takes the full width
    # (64 or 32 bits); n - 1 = 65..128 (mod 256) leaves the last block most nearly empty
    ty, top = (pa.int64(), 2**63 - 1) if wide else (pa.int32(), 2**31 - 1)
    for n in (66, 129, 256 + 100, 1000 * 256 + 66):
        values = np.resize(np.array([0, top, -1], ty.to_pandas_dtype()), n)
        bound = pqint.max_encoded_size(n)
        out = np.full(bound + 64, 0xAA, np.uint8)
        k = pqint.dbp_encode(values, wide, out[:bound])
        assert (out[bound:] == 0xAA).all(), n  # nothing written past the bound
        assert out[:k].tobytes() == _arrow_page(values, ty), n
        assert k >= ty.bit_width // 8 * (n - 1)  # every delta took the full width


def test_short_buffer_is_refused():
    with pytest.raises(ValueError, match="needs a uint8 buffer of"):
        pqint.dbp_encode(np.arange(1000), True, np.zeros(100, np.uint8))


def test_page_header_is_the_thrift_struct():
    from mmid.formats.pqjoin import _I32, _STRUCT

    for n, raw, packed in [(0, 0, 0), (1, 2, 3), (65536, 123_456, 99_999), (2**31 - 1, 1, 2**30)]:
        fields = [[1, _I32, 0], [2, _I32, raw], [3, _I32, packed],
                  [5, _STRUCT, [[1, _I32, n], [2, _I32, 5], [3, _I32, 3], [4, _I32, 3]]]]
        assert pqint._page_header(n, raw, packed) == pqint._thrift(fields)


def _events(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"t": 1_700_000_000_000_000 + np.cumsum(rng.integers(0, 3, n)),
            "x": rng.integers(0, 1280, n).astype(np.uint16),
            "y": rng.integers(0, 720, n).astype(np.uint16),
            "p": rng.integers(0, 2, n).astype(np.uint8)}


def _chunked(cols: dict[str, np.ndarray], cuts: list[int]) -> dict[str, list[np.ndarray]]:
    return {k: np.split(v, cuts) for k, v in cols.items()}


def test_row_group_reads_back_exactly_with_its_statistics():
    n = 3 * pqint.PAGE_ROWS + 1234
    cols = _events(n)
    # chunk edges on, before and after page boundaries, and an empty chunk
    piece = pqint.encode_int_row_group(
        _chunked(cols, [5, pqint.PAGE_ROWS, pqint.PAGE_ROWS, pqint.PAGE_ROWS + 1, 2 * n // 3]),
        EVENT_SCHEMA)
    table = pq.read_table(pa.BufferReader(piece))
    assert table.schema == EVENT_SCHEMA
    for k, v in cols.items():
        np.testing.assert_array_equal(table.column(k).to_numpy(), v)
    meta = pq.read_metadata(pa.BufferReader(piece))
    assert meta.num_rows == n and meta.num_row_groups == 1
    t = meta.row_group(0).column(0)
    assert t.statistics.has_min_max
    assert (t.statistics.min, t.statistics.max) == (cols["t"].min(), cols["t"].max())
    for c in range(4):
        col = meta.row_group(0).column(c)
        assert col.compression == "ZSTD"
        assert "DELTA_BINARY_PACKED" in col.encodings
        assert col.is_stats_set == (c == 0)
    # the same rows in other chunks: the same bytes (a rerun writes what a clean run wrote)
    assert pqint.encode_int_row_group(_chunked(cols, []), EVENT_SCHEMA) == piece


def test_pages_are_zstd_frames_of_the_encoded_values():
    cols = _events(1000)
    piece = pqint.encode_int_row_group(_chunked(cols, []), EVENT_SCHEMA, zstd_level=3)
    meta = pq.read_metadata(pa.BufferReader(piece)).row_group(0).column(1)
    reader = pqjoin._Reader(piece)
    reader.pos = meta.data_page_offset
    header = dict((fid, v) for fid, _, v in reader.struct())
    frame = piece[reader.pos:reader.pos + header[3]]
    raw = zstandard.ZstdDecompressor().decompress(frame, max_output_size=header[2])
    assert raw == _encode(cols["x"], False)


def test_joined_file_of_encoded_row_groups(tmp_path):
    sizes = [1, 70_000, 17] + [300] * 15  # over 15 row groups: the list's long form
    parts = [_events(n, seed) for seed, n in enumerate(sizes)]
    with cf.ThreadPoolExecutor(2) as pool:  # as ingest encodes them: on writer threads
        pieces = list(pool.map(lambda c: pqint.encode_int_row_group(_chunked(c, []), EVENT_SCHEMA),
                               parts))
    assert pieces == [pqint.encode_int_row_group(_chunked(c, []), EVENT_SCHEMA) for c in parts]
    joined = JoinedParquetFile(tmp_path / "events.parquet")
    for piece in pieces:
        joined.append(memoryview(piece))
    joined.close()
    f = pq.ParquetFile(tmp_path / "events.parquet")
    assert f.metadata.num_row_groups == len(sizes) and f.metadata.num_rows == sum(sizes)
    for g, cols in enumerate(parts):
        table = f.read_row_group(g)
        for k, v in cols.items():
            np.testing.assert_array_equal(table.column(k).to_numpy(), v)
        assert f.metadata.row_group(g).column(0).statistics.max == cols["t"].max()


def test_trigger_schema_is_written_too():
    cols = {"t": np.arange(10, dtype=np.int64), "p": np.ones(10, np.uint8),
            "id": np.zeros(10, np.uint8)}
    table = pq.read_table(pa.BufferReader(pqint.encode_int_row_group(_chunked(cols, []),
                                                                     TRIGGER_SCHEMA)))
    assert table.schema == TRIGGER_SCHEMA and table.column("t").to_pylist() == list(range(10))


def test_bad_input_is_refused():
    cols = _chunked(_events(10), [])
    with pytest.raises(ValueError, match="'x' has 9 rows, not 10"):
        pqint.encode_int_row_group({**cols, "x": [cols["x"][0][:9]]}, EVENT_SCHEMA)
    with pytest.raises(ValueError, match="'y' is not uint16"):
        pqint.encode_int_row_group({**cols, "y": [cols["y"][0].astype(np.int32)]}, EVENT_SCHEMA)
    with pytest.raises(ValueError, match="statistics are written for int64 columns"):
        pqint.encode_int_row_group(cols, EVENT_SCHEMA, statistics=("x",))
    with pytest.raises(ValueError, match="no column 'p'"):
        pqint.encode_int_row_group({k: v for k, v in cols.items() if k != "p"}, EVENT_SCHEMA)
    with pytest.raises(ValueError, match="'t' must be a list of 1-D numpy chunks"):
        pqint.encode_int_row_group({**cols, "t": cols["t"][0]}, EVENT_SCHEMA)
    floats = pa.schema([pa.field("t", pa.float64(), nullable=False)])
    with pytest.raises(ValueError, match="required integer columns"):
        pqint.encode_int_row_group({"t": [np.zeros(3)]}, floats)
    assert not pqint.supports(pa.schema([("t", pa.int64())]))  # nullable


def test_incompressible_first_page_sends_the_others_to_the_fast_level(monkeypatch):
    levels: list[tuple[int, int]] = []  # (level, bytes) of every compress call
    real = pqint._Scratch.compressor

    class Recording:
        def __init__(self, level, inner):
            self.level, self.inner = level, inner

        def compress(self, data):
            levels.append((self.level, len(data)))
            return self.inner.compress(data)

    monkeypatch.setattr(pqint._Scratch, "compressor",
                        lambda self, level: Recording(level, real(self, level)))
    n = 3 * pqint.PAGE_ROWS
    schema = pa.schema([pa.field("t", pa.int64(), nullable=False),
                        pa.field("x", pa.uint16(), nullable=False)])
    cols = {"t": np.repeat(np.arange(n // 8, dtype=np.int64), 8),  # runs: zstd shrinks them
            "x": RNG.integers(0, 2**16, n).astype(np.uint16)}  # random: it cannot
    piece = pqint.encode_int_row_group(_chunked(cols, []), schema, zstd_level=3)
    assert [lv for lv, _ in levels] == [3, 3, 3, 3, pqint.FAST_LEVEL, pqint.FAST_LEVEL]
    table = pq.read_table(pa.BufferReader(piece))
    np.testing.assert_array_equal(table.column("x").to_numpy(), cols["x"])


def test_column_chunk_sizes_and_offsets_describe_the_pages():
    # readers plan their reads from these (DuckDB does): every chunk's pages, walked from its
    # data page offset, must add up to its sizes, and the chunks must follow each other
    n = 2 * pqint.PAGE_ROWS + 77
    piece = pqint.encode_int_row_group(_chunked(_events(n), []), EVENT_SCHEMA)
    meta = pq.read_metadata(pa.BufferReader(piece))
    end = len(pqjoin.MAGIC)
    rg = meta.row_group(0)
    for c in range(rg.num_columns):
        col = rg.column(c)
        assert col.data_page_offset == end
        reader = pqjoin._Reader(piece)
        reader.pos = col.data_page_offset
        raw = packed = values = 0
        while values < n:
            start = reader.pos
            header = dict((fid, v) for fid, _, v in reader.struct())
            head = reader.pos - start
            raw += head + header[2]
            packed += head + header[3]
            values += dict((fid, v) for fid, _, v in header[5])[1]
            reader.pos += header[3]
        assert values == n
        assert (col.total_uncompressed_size, col.total_compressed_size) == (raw, packed)
        end = reader.pos
    assert rg.total_byte_size == sum(rg.column(c).total_uncompressed_size for c in range(4))
    assert end == len(piece) - 8 - meta.serialized_size
