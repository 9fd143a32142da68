"""Parquet row groups of integer columns, encoded by mmid: DELTA_BINARY_PACKED pages, zstd.

pyarrow's Parquet writer costs 25 ns an event for the four event columns, two thirds of
ingest's CPU. Most of it is zstd working through the byte-stream-split planes of ``x``, ``y``
and ``p`` (low-entropy bytes full of short matches, ~0.3 GB/s) and Arrow's delta encoder for
``t``. Here every integer column is delta-binary-packed by a compiled kernel (the page bytes
are exactly Arrow's own DELTA_BINARY_PACKED encoder's, the tests compare) and each page is
compressed with zstd (python-zstandard, which releases the GIL). The packed pages also
decode faster than byte-stream-split ones.

A column chunk whose first page zstd (at the configured level) shrinks by less than
``FIRST_PAGE_GAIN`` has its other pages compressed at level -7 (``FAST_LEVEL``, the lowest
the configuration allows). Packed coordinate deltas are incompressible: on a synthetic rig
recording zstd level 1 saves 0.0-0.4% of ``x`` and ``y``, at 1.8-2.2 ns a value (0.3-0.6 at
level -7), while times and polarities shrink by 20-45%. The first page is judged at the
configured level, not probed at the fast one: negative levels leave literals without
entropy coding, and there the rig recording's time pages shrink by 0.0% where level 1
takes 21-31% off them.

``encode_int_row_group`` returns a complete one-row-group Parquet file in memory, so
``pqjoin.JoinedParquetFile`` appends it like one written by pyarrow. Its footer is the one
pyarrow writes for the same schema (schema elements, logical types, the Arrow schema), with
this row group's metadata filled in. Data pages are version 1; the columns are required,
so pages carry no definition or repetition levels.
"""

from __future__ import annotations

import functools
import struct
import threading

import numba
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import zstandard

from mmid import __version__
from mmid.formats import pqjoin
from mmid.formats.pqjoin import _BINARY, _I32, _I64, _LIST, _STRUCT, _TRUE

# rows per data page: a multiple of the 128-value delta block, ~100 KB of packed 12-bit
# coordinates; larger pages cost nothing in reading and amortise the per-page zstd call
PAGE_ROWS = 1 << 16

# the least the configured level must save of a column chunk's first page for the other
# pages to be compressed at that level too, and the level they get otherwise (the fastest)
FIRST_PAGE_GAIN, FAST_LEVEL = 0.01, -7

# parquet.thrift enums and the FileMetaData field of the writer's name
_FMD_CREATED_BY = 6
_INT32, _INT64 = 1, 2
_RLE, _DELTA_BINARY_PACKED = 3, 5
_ZSTD = 6
_DATA_PAGE = 0

# values per block (Arrow's choice: 128 for INT32, 256 for INT64), in 4 miniblocks
_BLOCK32, _BLOCK64, _MINIBLOCKS = 128, 256, 4


# -- DELTA_BINARY_PACKED -------------------------------------------------------------------

@numba.njit(cache=True, nogil=True, inline="always")
def _varint(out, pos, v):  # pragma: no cover
    while v > np.uint64(0x7F):
        out[pos] = np.uint8((v & np.uint64(0x7F)) | np.uint64(0x80))
        pos += 1
        v >>= np.uint64(7)
    out[pos] = np.uint8(v)
    return pos + 1


@numba.njit(cache=True, nogil=True, inline="always")
def _zigzag(v):  # pragma: no cover
    return (np.uint64(v) << np.uint64(1)) ^ np.uint64(v >> 63)


@numba.njit(cache=True, nogil=True, inline="always")
def _bit_width(o):  # pragma: no cover
    w = 0
    for s in (32, 16, 8, 4, 2, 1):
        if o >> np.uint64(s):
            o >>= np.uint64(s)
            w += s
    return w + int(o)


@numba.njit(cache=True, nogil=True, inline="always")
def _store64(out, pos, v):  # pragma: no cover
    # eight byte stores of one word: LLVM merges them into one unaligned 64-bit store
    for i in range(8):
        out[pos + i] = np.uint8((v >> np.uint64(8 * i)) & np.uint64(0xFF))


@numba.njit(cache=True, nogil=True, inline="always")
def _miniblock(d, count, base, mask, out, width_at, pos):  # pragma: no cover
    """Pack ``count`` deltas ``d`` above ``base`` at ``out[pos:]``; write their bit width
    at ``out[width_at]``; return the new position."""
    o = np.uint64(0)
    for k in range(count):
        v = (d[k] - base) & mask
        d[k] = v
        o |= v
    w = _bit_width(o)
    out[width_at] = w
    uw = np.uint64(w)
    acc = np.uint64(0)
    nbits = np.uint64(0)
    if w:
        for k in range(count):
            v = d[k]
            acc |= v << nbits
            nbits += uw
            if nbits >= np.uint64(64):
                _store64(out, pos, acc)
                pos += 8
                nbits -= np.uint64(64)
                # the bits of v that did not fit (two shifts: a shift by 64 is undefined)
                acc = (v >> np.uint64(1)) >> (uw - nbits - np.uint64(1))
    if nbits:  # 32 values of an odd width end halfway through a word
        _store64(out, pos, acc)
        pos += 4
    return pos


def dbp_encode(values: np.ndarray, wide: bool, out: np.ndarray) -> int:
    """DELTA_BINARY_PACKED bytes of ``values`` (1-D integers) into ``out`` (uint8, at least
    ``max_encoded_size(len(values))`` bytes); returns their length.

    ``wide``: the column is INT64 (deltas wrap at 64 bits), else INT32 (at 32 bits, as the
    spec says for INT32 columns).
    """
    if out.dtype != np.uint8 or out.ndim != 1 or len(out) < max_encoded_size(len(values)):
        raise ValueError(f"dbp_encode needs a uint8 buffer of {max_encoded_size(len(values))} "
                         f"bytes for {len(values)} values, not {out.dtype} {out.shape}")
    return _dbp_kernel(values, wide, out)


@numba.njit(cache=True, nogil=True)
def _dbp_kernel(values, wide, out):  # pragma: no cover
    """``dbp_encode``'s compiled loop (``out`` unchecked: numba does not check bounds).

    Blocks of 4 miniblocks, as Arrow writes them (128 deltas a block for INT32, 256 for
    INT64): each block holds its smallest delta, then each miniblock the deltas above it
    in the fewest bits that fit.
    """
    n = values.shape[0]
    mask = np.uint64(0xFFFFFFFFFFFFFFFF) if wide else np.uint64(0xFFFFFFFF)
    block = _BLOCK64 if wide else _BLOCK32
    mb = block // _MINIBLOCKS
    pos = _varint(out, 0, np.uint64(block))
    pos = _varint(out, pos, np.uint64(_MINIBLOCKS))
    pos = _varint(out, pos, np.uint64(n))
    if n == 0:
        return _varint(out, pos, np.uint64(0))
    first = np.int64(values[0]) if wide else np.int64(np.int32(np.int64(values[0]) & 0xFFFFFFFF))
    pos = _varint(out, pos, _zigzag(first))
    d = np.zeros(_BLOCK64, np.uint64)
    # index through per-block views: offsets from zero spare numba's negative-index checks,
    # which otherwise keep these loops from being vectorised (1.5x the time)
    for s in range(0, n - 1, block):
        m = min(block, n - 1 - s)
        vb = values[s:s + m + 1]
        lo = np.int64(0x7FFFFFFFFFFFFFFF)
        if wide:
            for k in range(m):
                dv = np.int64(vb[k + 1]) - np.int64(vb[k])
                d[k] = np.uint64(dv)
                lo = min(lo, dv)
        else:
            for k in range(m):
                dv = np.int64(np.int32(np.int64(vb[k + 1]) - np.int64(vb[k])))
                d[k] = np.uint64(dv)
                lo = min(lo, dv)
        for k in range(m, block):  # the last miniblock is padded with zeros above the minimum
            d[k] = np.uint64(lo)
        pos = _varint(out, pos, _zigzag(lo))
        widths_at = pos
        pos += _MINIBLOCKS
        base = np.uint64(lo)
        used = (m + mb - 1) // mb
        for b in range(_MINIBLOCKS):
            if b >= used:  # unused miniblocks of the last block: width 0, no bytes
                out[widths_at + b] = 0
                continue
            if wide:  # literal sizes: the inlined loops get constant trip counts
                pos = _miniblock(d[64 * b:64 * b + 64], 64, base, mask, out, widths_at + b, pos)
            else:
                pos = _miniblock(d[32 * b:32 * b + 32], 32, base, mask, out, widths_at + b, pos)
    return pos


def max_encoded_size(n: int) -> int:
    """Bytes ``dbp_encode`` may write for ``n`` values (header, block heads, 64-bit deltas,
    and the 4 bytes a last half-word store writes past the end)."""
    blocks = (max(n - 1, 0) + _BLOCK32 - 1) // _BLOCK32
    return 4 * 10 + blocks * (10 + _MINIBLOCKS + _BLOCK32 * 8) + 4


# -- pages and the row group ---------------------------------------------------------------

class _Scratch(threading.local):
    """Per-thread buffers and zstd contexts (a ZstdCompressor is not thread-safe)."""

    def __init__(self) -> None:
        self.out = np.empty(max_encoded_size(PAGE_ROWS), np.uint8)
        self.compressors: dict[int, zstandard.ZstdCompressor] = {}

    def compressor(self, level: int) -> zstandard.ZstdCompressor:
        if level not in self.compressors:
            self.compressors[level] = zstandard.ZstdCompressor(level=level,
                                                               write_content_size=False)
        return self.compressors[level]


_scratch = _Scratch()


def _thrift(fields: list[list]) -> bytes:
    out = bytearray()
    pqjoin._write_struct(out, fields)
    return bytes(out)


def _page_header(nvalues: int, raw: int, packed: int) -> bytes:
    """A PageHeader (DATA_PAGE, DELTA_BINARY_PACKED values, RLE levels, no statistics) in
    Thrift compact bytes: a fixed layout, written directly rather than through ``_thrift``'s
    field lists, one a page (the tests compare the two)."""
    out = bytearray(b"\x15\x00\x15")  # field 1 type: DATA_PAGE; field 2 ...
    pqjoin._zigzag(out, raw)
    out.append(0x15)  # field 3
    pqjoin._zigzag(out, packed)
    out += b"\x2c\x15"  # field 5: DataPageHeader {field 1 ...
    pqjoin._zigzag(out, nvalues)
    out += b"\x15\x0a\x15\x06\x15\x06\x00\x00"  # encodings 5, 3, 3}, end
    return bytes(out)


def _statistics(lo: int, hi: int) -> list[list]:
    """The Statistics struct Arrow writes for a signed INT64 column without nulls."""
    lo_b, hi_b = struct.pack("<q", lo), struct.pack("<q", hi)
    return [[1, _BINARY, hi_b], [2, _BINARY, lo_b], [3, _I64, 0], [5, _BINARY, hi_b],
            [6, _BINARY, lo_b], [7, _TRUE, True], [8, _TRUE, True]]


def _pages(chunks: list[np.ndarray]):
    """``PAGE_ROWS``-row pages of a column given as consecutive chunks (joined only where a
    page spans a chunk boundary)."""
    held: list[np.ndarray] = []
    held_rows = 0
    for c in chunks:
        while len(c):
            if not held and len(c) >= PAGE_ROWS:
                yield c[:PAGE_ROWS]
                c = c[PAGE_ROWS:]
                continue
            take = min(PAGE_ROWS - held_rows, len(c))
            held.append(c[:take])
            held_rows += take
            c = c[take:]
            if held_rows == PAGE_ROWS:
                yield np.concatenate(held)
                held, held_rows = [], 0
    if held:
        yield held[0] if len(held) == 1 else np.concatenate(held)


def _column_chunk(name: str, chunks: list[np.ndarray], wide: bool, level: int,
                  with_stats: bool, offset: int) -> tuple[list[bytes], list[list], int, int]:
    """Pages of one column -> (their bytes, the ColumnChunk struct, uncompressed size,
    compressed size), the chunk starting at file ``offset``."""
    sc = _scratch
    cctx = sc.compressor(level)
    parts: list[bytes] = []
    raw_total = packed_total = 0
    npages = nvalues = 0
    lo = hi = None
    for page in _pages(chunks):
        n = len(page)
        k = dbp_encode(page, wide, sc.out)
        body = cctx.compress(sc.out[:k])
        if npages == 0 and len(body) > (1 - FIRST_PAGE_GAIN) * k:
            cctx = sc.compressor(min(FAST_LEVEL, level))
        head = _page_header(n, k, len(body))
        parts += [head, body]
        raw_total += len(head) + k
        packed_total += len(head) + len(body)
        npages += 1
        nvalues += n
        if with_stats:
            plo, phi = int(page.min()), int(page.max())
            lo = plo if lo is None else min(lo, plo)
            hi = phi if hi is None else max(hi, phi)
    meta: list[list] = [
        [1, _I32, _INT64 if wide else _INT32],
        [2, _LIST, (_I32, [_RLE, _DELTA_BINARY_PACKED])],
        [3, _LIST, (_BINARY, [name.encode()])],
        [4, _I32, _ZSTD],
        [5, _I64, nvalues],
        [6, _I64, raw_total],
        [7, _I64, packed_total],
        [9, _I64, offset]]
    if with_stats and lo is not None:
        meta.append([12, _STRUCT, _statistics(lo, hi)])
    meta.append([13, _LIST, (_STRUCT, [[[1, _I32, _DATA_PAGE], [2, _I32, _DELTA_BINARY_PACKED],
                                        [3, _I32, npages]]])])
    return parts, [[2, _I64, 0], [3, _STRUCT, meta]], raw_total, packed_total


# Arrow types this encoder writes, and whether their Parquet column is INT64
_WIDE = {pa.int64(): True, pa.uint64(): True, pa.int32(): False, pa.uint32(): False,
         pa.int16(): False, pa.uint16(): False, pa.int8(): False, pa.uint8(): False}


def supports(schema: pa.Schema) -> bool:
    """Whether every field is a required integer column this encoder writes."""
    return all(f.type in _WIDE and not f.nullable for f in schema)


@functools.cache
def _footer_template(schema: pa.Schema) -> tuple[list[list], ...]:
    """pyarrow's footer for ``schema`` (no rows), naming mmid as its writer: the file-level
    fields our footer repeats."""
    sink = pa.BufferOutputStream()
    # no table written: writing an empty one imports pandas (a fifth of a second)
    pq.ParquetWriter(sink, schema, compression="zstd", use_dictionary=False).close()
    _, footer = pqjoin.split_footer(sink.getvalue().to_pybytes())
    if not any(f[0] == pqjoin._FMD_ROW_GROUPS for f in footer):
        raise ValueError("pyarrow's footer template has no row-group list")
    for field in footer:
        if field[0] == _FMD_CREATED_BY:  # these pages are ours, not parquet-cpp's
            field[2] = f"mmid version {__version__}".encode()
    return tuple(footer)


def encode_int_row_group(columns: dict[str, list[np.ndarray]], schema: pa.Schema,
                         zstd_level: int = 1, statistics: tuple[str, ...] = ("t",)) -> bytes:
    """A one-row-group Parquet file of ``columns`` (each a list of consecutive numpy chunks,
    in ``schema`` order and dtypes), ``statistics`` (signed INT64 columns) with min/max."""
    if not supports(schema):
        raise ValueError(f"encode_int_row_group writes required integer columns, not {schema}")
    missing = [f.name for f in schema if f.name not in columns]
    if missing:
        raise ValueError(f"encode_int_row_group: no column {', '.join(map(repr, missing))}")
    for name, chunks in columns.items():
        if not isinstance(chunks, list | tuple) or not all(
                isinstance(c, np.ndarray) and c.ndim == 1 for c in chunks):
            raise ValueError(f"column {name!r} must be a list of 1-D numpy chunks")
    nrows = None
    parts: list[bytes] = [pqjoin.MAGIC]
    pos = len(pqjoin.MAGIC)
    ccs, raw_sum, packed_sum = [], 0, 0
    for f in schema:
        chunks = columns[f.name]
        n = sum(len(c) for c in chunks)
        if nrows is None:
            nrows = n
        elif n != nrows:
            raise ValueError(f"column {f.name!r} has {n} rows, not {nrows}")
        if any(c.dtype != f.type.to_pandas_dtype() for c in chunks):
            raise ValueError(f"column {f.name!r} is not {f.type}")
        if f.name in statistics and f.type != pa.int64():
            raise ValueError(f"statistics are written for int64 columns, not {f.name!r}")
        pages, cc, raw, packed = _column_chunk(f.name, chunks, _WIDE[f.type], zstd_level,
                                               f.name in statistics, pos)
        parts += pages
        pos += packed
        ccs.append(cc)
        raw_sum += raw
        packed_sum += packed
    row_group = [[1, _LIST, (_STRUCT, ccs)], [2, _I64, raw_sum], [3, _I64, nrows or 0],
                 [5, _I64, len(pqjoin.MAGIC)], [6, _I64, packed_sum]]
    footer = [list(f) for f in _footer_template(schema)]
    for field in footer:
        if field[0] == pqjoin._FMD_NUM_ROWS:
            field[2] = nrows or 0
        elif field[0] == pqjoin._FMD_ROW_GROUPS:
            field[2] = (_STRUCT, [row_group])
    tail = _thrift(footer)
    parts += [tail, struct.pack("<I", len(tail)), pqjoin.MAGIC]
    return b"".join(parts)


