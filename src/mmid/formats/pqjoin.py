"""One Parquet file from row groups encoded in parallel.

pyarrow encodes and compresses a row group's columns one after another on one thread, and a
file's row groups one after another. To use two cores, each row group is written as a
complete one-row-group Parquet file in memory (on any thread), and ``JoinedParquetFile``
appends their column chunks, in order, to one file whose footer lists every row group with
its offsets moved to where its bytes landed. For pieces pyarrow wrote, the result is byte
for byte the file one ``pq.ParquetWriter`` writing the same row groups in the same order
would have written (the tests compare): the column chunks are the same bytes, and the
footer is the one-row-group files' footer with the row group list, row count and offsets
changed. ``pqint``'s pieces (event and trigger tables) are joined the same way.

The footer is Thrift compact protocol; this module reads it generically (structs, lists,
integers, binaries) and writes it back field for field, so it only needs to know which
fields are file offsets and counts.
"""

from __future__ import annotations

import struct
from pathlib import Path

from mmid.errors import BagIncomplete

MAGIC = b"PAR1"

# compact protocol type ids
_STOP, _TRUE, _FALSE, _BYTE, _I16, _I32, _I64, _DOUBLE, _BINARY, _LIST, _SET, _MAP, _STRUCT = \
    range(13)

# parquet.thrift field ids (FileMetaData / RowGroup / ColumnChunk / ColumnMetaData)
_FMD_NUM_ROWS, _FMD_ROW_GROUPS = 3, 4
_RG_COLUMNS, _RG_FILE_OFFSET, _RG_ORDINAL = 1, 5, 7
_CC_FILE_OFFSET, _CC_META, _CC_OFFSET_INDEX, _CC_COLUMN_INDEX = 2, 3, 4, 6
_CMD_OFFSETS = (9, 10, 11, 14)  # data page, index page, dictionary page, bloom filter


# -- reading -------------------------------------------------------------------------------

class _Reader:
    def __init__(self, data: bytes) -> None:
        self.data, self.pos = data, 0

    def byte(self) -> int:
        b = self.data[self.pos]
        self.pos += 1
        return b

    def varint(self) -> int:
        shift = result = 0
        while True:
            b = self.byte()
            result |= (b & 0x7F) << shift
            if not b & 0x80:
                return result
            shift += 7

    def zigzag(self) -> int:
        v = self.varint()
        return (v >> 1) ^ -(v & 1)

    def value(self, ty: int) -> object:
        if ty in (_TRUE, _FALSE):  # a bool inside a list: one byte
            return self.byte() == _TRUE
        if ty == _BYTE:
            return self.byte()
        if ty in (_I16, _I32, _I64):
            return self.zigzag()
        if ty == _DOUBLE:
            self.pos += 8
            return self.data[self.pos - 8:self.pos]
        if ty == _BINARY:
            n = self.varint()
            self.pos += n
            return self.data[self.pos - n:self.pos]
        if ty in (_LIST, _SET):
            head = self.byte()
            n, ety = head >> 4, head & 0x0F
            if n == 15:
                n = self.varint()
            return (ety, [self.value(ety) for _ in range(n)])
        if ty == _STRUCT:
            return self.struct()
        raise ValueError(f"thrift type {ty} is not used by Parquet footers")

    def struct(self) -> list[list]:
        """Fields as [field id, type, value] in the order they were written."""
        fields: list[list] = []
        last = 0
        while True:
            head = self.byte()
            if head == _STOP:
                return fields
            ty, delta = head & 0x0F, head >> 4
            fid = last + delta if delta else self.zigzag()
            if ty in (_TRUE, _FALSE):
                fields.append([fid, ty, ty == _TRUE])
            else:
                fields.append([fid, ty, self.value(ty)])
            last = fid


# -- writing -------------------------------------------------------------------------------

def _varint(out: bytearray, v: int) -> None:
    while v > 0x7F:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    out.append(v)


def _zigzag(out: bytearray, v: int) -> None:
    _varint(out, (v << 1) ^ (v >> 63))


def _write_value(out: bytearray, ty: int, v: object) -> None:
    if ty in (_TRUE, _FALSE):
        out.append(_TRUE if v else _FALSE)
    elif ty == _BYTE:
        out.append(v)  # type: ignore[arg-type]
    elif ty in (_I16, _I32, _I64):
        _zigzag(out, v)  # type: ignore[arg-type]
    elif ty == _DOUBLE:
        out += v  # type: ignore[operator]
    elif ty == _BINARY:
        _varint(out, len(v))  # type: ignore[arg-type]
        out += v  # type: ignore[operator]
    elif ty in (_LIST, _SET):
        ety, items = v  # type: ignore[misc]
        if len(items) < 15:
            out.append((len(items) << 4) | ety)
        else:
            out.append(0xF0 | ety)
            _varint(out, len(items))
        for item in items:
            _write_value(out, ety, item)
    else:
        _write_struct(out, v)  # type: ignore[arg-type]


def _write_struct(out: bytearray, fields: list[list]) -> None:
    last = 0
    for fid, ty, v in fields:
        head_ty = (_TRUE if v else _FALSE) if ty in (_TRUE, _FALSE) else ty
        if 0 < fid - last <= 15:
            out.append(((fid - last) << 4) | head_ty)
        else:
            out.append(head_ty)
            _zigzag(out, fid)
        if ty not in (_TRUE, _FALSE):
            _write_value(out, ty, v)
        last = fid
    out.append(_STOP)


def _field(fields: list[list], fid: int) -> list | None:
    return next((f for f in fields if f[0] == fid), None)


def _shift(fields: list[list], fids: tuple[int, ...], by: int) -> None:
    for f in fields:
        if f[0] in fids and f[2]:  # 0: not set (Arrow writes the deprecated file_offset as 0)
            f[2] += by


# -- the joined file -----------------------------------------------------------------------

def split_footer(piece: bytes | memoryview) -> tuple[bytes, list[list]]:
    """A one-file Parquet ``piece`` -> (its column chunk bytes, its parsed footer)."""
    if piece[:4] != MAGIC or piece[-4:] != MAGIC:
        raise ValueError("not a Parquet file")
    (flen,) = struct.unpack_from("<I", piece, len(piece) - 8)
    start = len(piece) - 8 - flen
    return piece[4:start], _Reader(bytes(piece[start:len(piece) - 8])).struct()


class JoinedParquetFile:
    """Appends one-row-group Parquet files (as bytes, in order) into one Parquet file."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.f = open(path, "wb")  # noqa: SIM115 (closed by close())
        self.f.write(MAGIC)
        self.pos = len(MAGIC)
        self.footer: list[list] | None = None
        self.row_groups: list = []
        self.rows = 0

    def append(self, piece: bytes | memoryview) -> None:
        body, footer = split_footer(piece)
        groups = _field(footer, _FMD_ROW_GROUPS)
        rows = _field(footer, _FMD_NUM_ROWS)
        if groups is None or rows is None:
            raise ValueError("a Parquet footer without row groups")
        by = self.pos - len(MAGIC)  # the piece's bytes start after its own magic
        for rg in groups[2][1]:
            _shift(rg, (_RG_FILE_OFFSET,), by)
            for cc in _field(rg, _RG_COLUMNS)[2][1]:  # type: ignore[index]
                _shift(cc, (_CC_FILE_OFFSET, _CC_OFFSET_INDEX, _CC_COLUMN_INDEX), by)
                meta = _field(cc, _CC_META)
                if meta is not None:
                    _shift(meta[2], _CMD_OFFSETS, by)
            ordinal = _field(rg, _RG_ORDINAL)  # (pyarrow 26 does not write it)
            if ordinal is not None:
                ordinal[2] = len(self.row_groups)
            self.row_groups.append(rg)
        self.rows += rows[2]
        if self.footer is None:
            self.footer = footer
        self.f.write(body)
        self.pos += len(body)

    def close(self) -> None:
        try:
            if self.footer is None:
                raise BagIncomplete(f"{self.path}: no row groups were written")
            _field(self.footer, _FMD_ROW_GROUPS)[2] = (_STRUCT, self.row_groups)  # type: ignore[index]
            _field(self.footer, _FMD_NUM_ROWS)[2] = self.rows  # type: ignore[index]
            out = bytearray()
            _write_struct(out, self.footer)
            self.f.write(bytes(out) + struct.pack("<I", len(out)) + MAGIC)
        finally:
            self.f.close()

    def abort(self) -> None:
        self.f.close()
