"""The release's sample files: deterministic, numpy-readable .npz, checksummed as written.

A sample file is a zip of ``.npy`` members in a fixed order, with fixed dates and
attributes, so the same arrays give the same bytes. Each member is stored or, where asked,
deflated; the file is written in one pass that also computes its SHA-256, so a release never
reads its largest files back to checksum them.

Deflate and CRC-32 are libdeflate's (the ``deflate`` package, which bundles its C source):
standard zip deflate, which ``numpy.load`` reads with the standard library alone. libdeflate's
output is a function of its input, its level and its version (its author: "no version of
libdeflate has ever been non-deterministic"); it picks CPU-specific code only for checksums,
whose value is fixed by their definition. So the pinned ``deflate`` gives the same bytes in
every process and on every machine. ISA-L, used before, did not: the same member deflated to
other streams run to run on one CPU. zlib is not an option either: its version is the
system's, not the lock's (distributions ship zlib-ng's, whose streams differ).
"""

from __future__ import annotations

import hashlib
import io
import struct
import zipfile
from collections.abc import Collection
from pathlib import Path

import deflate as libdeflate
import numpy as np

from mmid.errors import ConfigError
from mmid.formats.files import sha256_file

# A fixed zip timestamp (the earliest zip can store) keeps sample files byte-identical.
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
DEFLATE_LEVELS = range(1, 13)  # libdeflate's levels (1 fastest, 12 smallest)


def _npy_header(arr: np.ndarray) -> bytes:
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, np.lib.format.header_data_from_array_1_0(arr))
    return header.getvalue()


def _prepare(arrays: dict[str, np.ndarray], deflate: Collection[str],
             level: int) -> dict[str, np.ndarray]:
    """The members as C-contiguous arrays, once ``deflate`` and ``level`` are checked."""
    unknown = set(deflate) - set(arrays)
    if unknown:
        raise ValueError(f"deflate names {sorted(unknown)}, not members of {list(arrays)}")
    if deflate and level not in DEFLATE_LEVELS:
        raise ValueError(f"deflate level {level!r} is not one of libdeflate's 1-12")
    return {name: np.ascontiguousarray(a) for name, a in arrays.items()}


def write_npz(f, arrays: dict[str, np.ndarray]) -> None:
    """Write a numpy-readable .npz of stored members through ``zipfile`` to the binary file
    ``f``: fixed member order, dates and attributes.

    The reference layout ``write_sample`` reproduces, and its way for samples past zip's
    4 GiB (zip64), which that one-pass writer does not write. Nothing is deflated here:
    zipfile deflates with the system's zlib, whose bytes the lock does not pin.
    """
    arrays = _prepare(arrays, (), 1)
    with zipfile.ZipFile(f, "w", allowZip64=True) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_STORED
            info.create_system = 3
            info.external_attr = 0o644 << 16
            header = _npy_header(arr)
            info.file_size = len(header) + arr.nbytes
            with zf.open(info, "w") as m:
                m.write(header)
                if arr.nbytes:
                    m.write(memoryview(arr.reshape(-1).view(np.uint8)))


# The records of a zip without zip64, packed field by field as zipfile packs them (local
# header, central directory entry, end record), so write_sample's stored members are
# write_npz's bytes: a test holds them equal.
_LOCAL_HEADER = struct.Struct("<4s2B4HL2L2H")
_CENTRAL_ENTRY = struct.Struct("<4s4B4HL2L5H2L")
_END_RECORD = struct.Struct("<4s4H2LH")
_ZIP_VERSION = 20  # what zipfile records for stored and deflated members without zip64
# zipfile turns a member zip64 from 1/1.05 of its 4 GiB limit on; stay clear of that, larger
# samples go through zipfile itself
_ZIP_SMALL = int(zipfile.ZIP64_LIMIT / 1.05) - (1 << 20)
_BLOCK = 1 << 20  # hashed, checksummed or deflated, then written while still in the cache


def _needs_zip64(arrays: dict[str, np.ndarray]) -> bool:
    return sum(a.nbytes for a in arrays.values()) > _ZIP_SMALL


def _refuse_deflated_zip64(path, deflate: Collection[str]) -> None:
    if deflate:
        raise ConfigError(f"{path}: a sample past zip's 4 GiB cannot have deflated members "
                          f"({sorted(deflate)}); set export.deflate: [] to store them")


def _dos_date_time(dt: tuple[int, ...]) -> tuple[int, int]:
    return ((dt[0] - 1980) << 9 | dt[1] << 5 | dt[2], dt[3] << 11 | dt[4] << 5 | dt[5] // 2)


def _write_all(f, data: memoryview) -> None:
    while data:  # a raw file may take less than asked
        data = data[f.write(data):]


def _blocks(data: memoryview):
    for start in range(0, len(data), _BLOCK):
        yield data[start:start + _BLOCK]


def _deflated(header: bytes, data: memoryview, level: int) -> tuple[int, list[bytes]]:
    """CRC-32 and the raw deflate stream of one member (its .npy header, then its data).

    libdeflate takes a whole buffer, not a stream: the member is copied once behind its
    header (a few MB; deflating it costs more than the copy).
    """
    member = bytearray(len(header) + len(data))
    member[:len(header)] = header
    member[len(header):] = data
    return libdeflate.crc32(member), [libdeflate.deflate_compress(member, level)]


def _write_zip(f, arrays: dict[str, np.ndarray], deflate: Collection[str], level: int,
               sha) -> int:
    """Write the sample zip to ``f`` in one pass, feeding ``sha``; return its size."""
    date, time_ = _dos_date_time(_ZIP_DATE)
    central = []
    offset = 0

    def put(piece) -> None:
        sha.update(piece)
        _write_all(f, memoryview(piece))

    for name, arr in arrays.items():
        header = _npy_header(arr)
        data = memoryview(arr.reshape(-1).view(np.uint8)) if arr.nbytes else memoryview(b"")
        size = len(header) + arr.nbytes
        if name in deflate:
            method = zipfile.ZIP_DEFLATED
            crc, pieces = _deflated(header, data, level)
            stored = sum(len(p) for p in pieces)
        else:  # the CRC goes in the header before the data: a pass of its own
            method, stored = zipfile.ZIP_STORED, size
            crc = libdeflate.crc32(data, libdeflate.crc32(header))
            pieces = [header, *_blocks(data)]
        fname = f"{name}.npy".encode("ascii")
        local = _LOCAL_HEADER.pack(b"PK\x03\x04", _ZIP_VERSION, 0, 0, method, time_, date, crc,
                                   stored, size, len(fname), 0) + fname
        put(local)
        for piece in pieces:
            put(piece)
        central.append(_CENTRAL_ENTRY.pack(
            b"PK\x01\x02", _ZIP_VERSION, 3, _ZIP_VERSION, 0, 0, method, time_, date, crc,
            stored, size, len(fname), 0, 0, 0, 0, 0o644 << 16, offset) + fname)
        offset += len(local) + stored
    directory = b"".join(central)
    put(directory + _END_RECORD.pack(b"PK\x05\x06", 0, 0, len(central), len(central),
                                     len(directory), offset, 0))
    return offset + len(directory) + _END_RECORD.size


def write_sample(path: Path, arrays: dict[str, np.ndarray], deflate: Collection[str] = (),
                 level: int = 1) -> dict:
    """Write one sample's .npz; return its size, sha256 and members.

    One pass: each member's CRC-32 first, as its header needs it (deflated members are
    compressed into memory on the way), then SHA-256 and the write block by block, so the
    sample is never read back: at the EVK4's resolution, reading and hashing 34 MB again was
    a third of export. Samples past zip's 4 GiB go through ``write_npz`` and are hashed after;
    they are stored whole (deflating one is refused with ConfigError, before anything is
    written).
    """
    arrays = _prepare(arrays, deflate, level)
    members = {name: f"{a.dtype}{list(a.shape)}" for name, a in arrays.items()}
    if _needs_zip64(arrays):
        _refuse_deflated_zip64(path, deflate)
        with open(path, "wb") as f:
            write_npz(f, arrays)
        return {"size": path.stat().st_size, "sha256": sha256_file(path), "members": members}
    sha = hashlib.sha256()
    with open(path, "wb", buffering=0) as f:
        size = _write_zip(f, arrays, deflate, level, sha)
    return {"size": size, "sha256": sha.hexdigest(), "members": members}


def npz_bytes(arrays: dict[str, np.ndarray], deflate: Collection[str] = (),
              level: int = 1) -> bytes:
    """``write_sample``'s bytes, in memory."""
    arrays = _prepare(arrays, deflate, level)
    buf = io.BytesIO()
    if _needs_zip64(arrays):
        _refuse_deflated_zip64("<in memory>", deflate)
        write_npz(buf, arrays)
    else:
        _write_zip(buf, arrays, deflate, level, hashlib.sha256())
    return buf.getvalue()


def cast_member(name: str, arr: np.ndarray, dtypes: dict) -> np.ndarray:
    """``arr`` in the dtype ``dtypes`` asks for ``name`` (floating-point members only)."""
    want = dtypes.get(name)
    if want is None or np.dtype(want) == arr.dtype:
        return arr
    check_cast(name, arr.dtype, want)
    return arr.astype(want)


def check_cast(name: str, have: np.dtype, want: str) -> None:
    if np.dtype(have).kind != "f" or np.dtype(want).kind != "f":
        raise ConfigError(f"export.dtypes: cannot store {name!r} ({np.dtype(have)}) as {want}; "
                          "only floating-point arrays may change dtype, to another float")
