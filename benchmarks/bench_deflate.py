"""Deflate of a release's sample members: libdeflate (what mmid.formats.npz uses) against ISA-L
(what it used before) and zlib, side by side on the same members, interleaved file by file.

    python benchmarks/bench_deflate.py release/0.1.0 [--level 1] [--repeat 3]

For every sample file of the release, its deflated members are deflated again by each library
(ISA-L streaming in 1 MiB blocks as mmid did, libdeflate whole, zlib streaming); prints each
library's CPU time, throughput and output size over all members, and how many members ISA-L
and libdeflate deflated to other bytes when asked twice in the same process.
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import time
import zipfile
import zlib
from pathlib import Path

import deflate as libdeflate
import numpy as np
from isal import isal_zlib

BLOCK = 1 << 20


def _stream(compressobj, data: bytes) -> bytes:
    out = [compressobj.compress(data[i:i + BLOCK]) for i in range(0, len(data), BLOCK)]
    out.append(compressobj.flush())
    return b"".join(out)


def isal(data: bytes, level: int) -> bytes:
    return _stream(isal_zlib.compressobj(min(level, 3), zlib.DEFLATED, -15), data)


def zlib_(data: bytes, level: int) -> bytes:
    return _stream(zlib.compressobj(level, zlib.DEFLATED, -15), data)


def libdeflate_(data: bytes, level: int) -> bytes:
    return libdeflate.deflate_compress(data, level)


CODECS = {"libdeflate": libdeflate_, "isal": isal, "zlib": zlib_}


def members(path: Path) -> list[bytes]:
    """The uncompressed .npy bytes of a sample file's deflated members."""
    with zipfile.ZipFile(path) as zf:
        return [zf.read(i) for i in zf.infolist() if i.compress_type == zipfile.ZIP_DEFLATED]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("release", type=Path, nargs="?", default=Path("release/0.1.0"))
    ap.add_argument("--level", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    files = sorted(args.release.rglob("samples/*/*.npz"))
    data = [m for f in files for m in members(f)]
    raw = sum(len(m) for m in data)
    print(f"{len(files)} sample files, {len(data)} deflated members, {raw / 1e6:.1f} MB")
    cpu = {name: [] for name in CODECS}
    size = dict.fromkeys(CODECS, 0)
    differ = dict.fromkeys(CODECS, 0)
    for _ in range(args.repeat):
        totals = dict.fromkeys(CODECS, 0.0)
        for m in data:  # interleaved member by member: the machine's load hits all alike
            for name, codec in CODECS.items():
                t = time.process_time()
                out = codec(m, args.level)
                totals[name] += time.process_time() - t
                size[name] = size[name] + len(out) if _ == 0 else size[name]
                if _ == 0 and codec(m, args.level) != out:
                    differ[name] += 1
        for name in CODECS:
            cpu[name].append(totals[name])
    print(f"level {args.level}, {args.repeat} rounds, CPU seconds (median):")
    ref = float(np.median(cpu["isal"]))
    for name in CODECS:
        med = float(np.median(cpu[name]))
        print(f"  {name:10s} {med:7.3f} s  {raw / med / 1e6:8.0f} MB/s  x{med / ref:5.2f} of isal"
              f"  out {size[name] / 1e6:7.2f} MB ({100 * size[name] / raw:4.1f}%)"
              f"  other bytes on a 2nd try: {differ[name]} of {len(data)}")


if __name__ == "__main__":
    main()
