"""The ``files.json`` entry of a released file: what it is, by content.

Written by export and release, checked by ``mmid verify``: size and SHA-256 of every file, and
its rows (Parquet), shape and dtype (``.npy``) or members (``.npz``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid.formats.files import sha256_file


def describe_file(path: Path, rel: str) -> dict:
    """size, sha256 and rows (Parquet) or shape/dtype (.npy) or members (.npz) of one file."""
    entry: dict = {"size": path.stat().st_size, "sha256": sha256_file(path)}
    if rel.endswith(".parquet"):
        entry["rows"] = pq.ParquetFile(path).metadata.num_rows
    elif rel.endswith(".npy"):
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
        entry["shape"], entry["dtype"] = list(arr.shape), str(arr.dtype)
    elif rel.endswith(".npz"):
        with np.load(path, allow_pickle=False) as z:
            entry["members"] = {}
            for name in z.files:
                with z.zip.open(f"{name}.npy") as f:
                    version = np.lib.format.read_magic(f)
                    read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                            else np.lib.format.read_array_header_2_0)
                    shape, _, dtype = read(f)
                entry["members"][name] = f"{dtype}{list(shape)}"
    return entry
