"""The release's sample files: deterministic, numpy-readable .npz, checksummed as written.

A sample file is a zip of ``.npy`` members in a fixed order, with fixed dates and
attributes, so the same arrays always give the same bytes. Stored (uncompressed) members are
written in one pass that also computes the file's SHA-256, so a release never reads its
largest files back to checksum them.
"""

from __future__ import annotations

import hashlib
import io
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

from mmid.errors import ConfigError
from mmid.io import sha256_file

# A fixed zip timestamp (the earliest zip can store) keeps sample files byte-identical.
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def write_npz(f, arrays: dict[str, np.ndarray], compression: str = "stored",
              level: int = 1) -> None:
    """Write a numpy-readable .npz to the binary file ``f``: fixed member order, dates and
    attributes, so the same arrays always give the same bytes.

    Each member's .npy header and data stream straight into the zip (no in-memory copy of
    the dense arrays, which are tens of MB per sample at the EVK4's resolution).
    """
    method = zipfile.ZIP_DEFLATED if compression == "deflate" else zipfile.ZIP_STORED
    with zipfile.ZipFile(f, "w", compression=method, allowZip64=True,
                         compresslevel=level if method == zipfile.ZIP_DEFLATED else None) as zf:
        for name in arrays:
            arr = np.ascontiguousarray(arrays[name])
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.compress_type = method
            info.create_system = 3
            info.external_attr = 0o644 << 16
            header = io.BytesIO()
            np.lib.format.write_array_header_1_0(
                header, np.lib.format.header_data_from_array_1_0(arr))
            info.file_size = header.tell() + arr.nbytes
            with zf.open(info, "w") as m:
                m.write(header.getvalue())
                if arr.nbytes:
                    m.write(memoryview(arr.reshape(-1).view(np.uint8)))


# The records of a zip whose members are stored, packed field by field as zipfile packs them
# (local header, central directory entry, end record), so write_sample's bytes are
# write_npz's: a test holds them equal.
_LOCAL_HEADER = struct.Struct("<4s2B4HL2L2H")
_CENTRAL_ENTRY = struct.Struct("<4s4B4HL2L5H2L")
_END_RECORD = struct.Struct("<4s4H2LH")
_ZIP_VERSION = 20  # what zipfile records for stored members without zip64
# zipfile turns a member zip64 from 1/1.05 of its 4 GiB limit on; stay clear of that, larger
# samples go through zipfile itself
_ZIP_SMALL = int(zipfile.ZIP64_LIMIT / 1.05) - (1 << 20)
_HASH_BLOCK = 1 << 20  # hashed then written while it is still in the cache


def _dos_date_time(dt: tuple[int, ...]) -> tuple[int, int]:
    return ((dt[0] - 1980) << 9 | dt[1] << 5 | dt[2], dt[3] << 11 | dt[4] << 5 | dt[5] // 2)


def _write_all(f, data: memoryview) -> None:
    while data:  # a raw file may take less than asked
        data = data[f.write(data):]


def write_sample(path: Path, arrays: dict[str, np.ndarray], compression: str = "stored",
                 level: int | None = 1) -> dict:
    """Write one sample's .npz (``write_npz``'s bytes); return its size, sha256 and members.

    For stored members the file is written in one pass that also checksums it (CRC-32 of each
    member first, as its header needs it; then SHA-256 and the write block by block), so the
    sample is never read back: at the EVK4's resolution, reading and hashing 34 MB again was
    a third of export. Compressed samples go through zipfile and are hashed after.
    """
    arrays = {name: np.ascontiguousarray(a) for name, a in arrays.items()}
    members = {name: f"{a.dtype}{list(a.shape)}" for name, a in arrays.items()}
    if compression != "stored" or sum(a.nbytes for a in arrays.values()) > _ZIP_SMALL:
        with open(path, "wb") as f:
            write_npz(f, arrays, compression, level)
        return {"size": path.stat().st_size, "sha256": sha256_file(path), "members": members}
    date, time_ = _dos_date_time(_ZIP_DATE)
    sha = hashlib.sha256()
    central = []
    offset = 0
    with open(path, "wb", buffering=0) as f:
        for name, arr in arrays.items():
            npy = io.BytesIO()
            np.lib.format.write_array_header_1_0(
                npy, np.lib.format.header_data_from_array_1_0(arr))
            npy_header = npy.getvalue()
            data = memoryview(arr.reshape(-1).view(np.uint8)) if arr.nbytes else memoryview(b"")
            crc = zlib.crc32(data, zlib.crc32(npy_header))
            size = len(npy_header) + arr.nbytes
            fname = f"{name}.npy".encode("ascii")
            local = _LOCAL_HEADER.pack(b"PK\x03\x04", _ZIP_VERSION, 0, 0, zipfile.ZIP_STORED,
                                       time_, date, crc, size, size, len(fname), 0) + fname
            for piece in (local, npy_header):
                sha.update(piece)
                _write_all(f, memoryview(piece))
            for start in range(0, len(data), _HASH_BLOCK):
                block = data[start:start + _HASH_BLOCK]
                sha.update(block)
                _write_all(f, block)
            central.append(_CENTRAL_ENTRY.pack(
                b"PK\x01\x02", _ZIP_VERSION, 3, _ZIP_VERSION, 0, 0, zipfile.ZIP_STORED, time_,
                date, crc, size, size, len(fname), 0, 0, 0, 0, 0o644 << 16, offset) + fname)
            offset += len(local) + size
        directory = b"".join(central)
        tail = directory + _END_RECORD.pack(b"PK\x05\x06", 0, 0, len(central), len(central),
                                            len(directory), offset, 0)
        sha.update(tail)
        _write_all(f, memoryview(tail))
    return {"size": offset + len(tail), "sha256": sha.hexdigest(), "members": members}


def npz_bytes(arrays: dict[str, np.ndarray], compression: str = "stored",
              level: int = 1) -> bytes:
    """``write_npz`` into memory."""
    buf = io.BytesIO()
    write_npz(buf, arrays, compression, level)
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
