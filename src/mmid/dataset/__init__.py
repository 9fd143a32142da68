"""The dataset, as its users read it: a released mmid dataset, with numpy and pyarrow alone.

    rel = open_release("release/0.1.0")
    for s in rel.samples("train", "davis", modalities=["depth", "acc"]):
        s["depth"]  # (H, W) float32 metres, 0 = invalid

Every timestamp is int64 microseconds in the reference (D435i) clock. Modules:

- ``reader``: ``open_release``, ``Release`` (splits, samples, events, metadata), ``read_npz``
  (a sample file, CRC-32 checked);
- ``verify``: ``verify_release`` / ``release_problems``, every checksum, listing, split and
  table schema of a release rechecked (``mmid verify``).

Nothing here needs more than the base install (numpy, pyarrow).
"""

from mmid.dataset.reader import Release, open_release, read_npz
from mmid.dataset.verify import release_problems, verify_release

__all__ = ["Release", "open_release", "read_npz", "release_problems", "verify_release"]
