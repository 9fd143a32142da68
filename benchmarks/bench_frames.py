"""A compressed stream's frames read decoded from the recorded table against the decoded stack.

Ingests a bag with ``ingest.keep_decoded_frames`` (both forms, in a temporary folder), then
reads every frame of each compressed stream both ways, in turns, ``--repeat`` rounds, and
prints the CPU and wall milliseconds a frame (medians), the two forms' sizes, and whether every
frame is identical. The stack is read with the page cache warm (it was just written), the most
favourable case for it.

    .venv/bin/python benchmarks/bench_frames.py [BAG] [--repeat 3]

BAG defaults to the demo's compressed recording (syn_classroom_compressed, after
``make release``).
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from mmid.formats.frame_rows import RecordedRows
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.npy import NpyRows
from mmid.ingest import run_ingest

DEMO_BAG = Path(__file__).resolve().parents[1] / "data/synthetic/syn_classroom_compressed/bag"


def read_all(rows: NpyRows | RecordedRows) -> tuple[float, float]:
    """CPU and wall ms a frame to read every frame of ``rows`` into one buffer."""
    buf = np.empty(rows.shape[1:], rows.dtype)
    cpu, wall = time.process_time(), time.perf_counter()
    for i in range(rows.shape[0]):
        rows.row(i, buf)
    n = rows.shape[0]
    return (time.process_time() - cpu) / n * 1e3, (time.perf_counter() - wall) / n * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bag", type=Path, nargs="?", default=DEMO_BAG)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_frames_") as tmp:
        out = Path(tmp) / "ingest"
        t = time.perf_counter()
        report = run_ingest(args.bag, out, {"keep_decoded_frames": True})
        print(f"{args.bag}: ingested with both forms in {time.perf_counter() - t:.1f} s")
        layout = IngestLayout(out)
        streams = [s for s, info in report["streams"]["frames"].items() if info.get("recorded")]
        if not streams:
            raise SystemExit(f"{args.bag}: no frame stream recorded compressed")
        print("| stream | frames | stack MB | recorded MB | stack ms CPU (wall) | "
              "recorded ms CPU (wall) | identical |")
        print("|---|---:|---:|---:|---:|---:|---|")
        for stream in streams:
            times: dict[str, list[tuple[float, float]]] = {"stack": [], "recorded": []}
            for _ in range(args.repeat):
                with NpyRows(layout.frames(stream)) as rows:
                    times["stack"].append(read_all(rows))
                with RecordedRows(layout.recorded_frames(stream)) as rows:
                    times["recorded"].append(read_all(rows))
                    n = rows.shape[0]
            with NpyRows(layout.frames(stream)) as a, \
                    RecordedRows(layout.recorded_frames(stream)) as b:
                same = all(np.array_equal(a.row(i), b.row(i)) for i in range(n))
            med = {k: (statistics.median(c for c, _ in v), statistics.median(w for _, w in v))
                   for k, v in times.items()}
            mb = {k: p.stat().st_size / 1e6 for k, p in
                  (("stack", layout.frames(stream)), ("recorded", layout.recorded_frames(stream)))}
            print(f"| {stream} | {n} | {mb['stack']:.0f} | {mb['recorded']:.0f} | "
                  f"{med['stack'][0]:.1f} ({med['stack'][1]:.1f}) | {med['recorded'][0]:.1f} "
                  f"({med['recorded'][1]:.1f}) | {'yes' if same else 'NO'} |")


if __name__ == "__main__":
    main()
