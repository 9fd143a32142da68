"""The dataset, as its users read it: a released mmid dataset, with numpy and pyarrow alone.

    rel = open_release("release/0.1.0")
    for s in rel.samples("train", "davis", modalities=["depth", "acc"]):
        s["depth"]  # (H, W) float32 metres, 0 = invalid

Every timestamp is int64 microseconds in the reference (D435i) clock. Modules:

- ``reader``: ``open_release``, ``Release`` (splits, samples, events, metadata), ``read_sample``
  (a sample file's members, CRC-32 checked, the depth in metres), ``read_npz`` (the members as
  stored, as ``numpy.load`` gives them), ``EventStore`` (one camera's events, kept open for many
  windows);
- ``verify``: ``verify_release`` / ``release_problems``, every checksum, listing, split and
  table schema of a release rechecked (``mmid verify``).

- ``torch_dataset``: ``ReleaseDataset`` (a split as a PyTorch ``Dataset`` of tensors, by camera
  and modality) and ``collate`` (batches, the raw events' varying lengths included).

Nothing here needs more than the base install (numpy, pyarrow) but ``ReleaseDataset`` and
``collate``, which need torch (the ``torch`` extra) and are imported on first access, so that
``import mmid.dataset`` never imports torch.
"""

import importlib

from mmid.dataset.reader import Release, open_release, read_npz, read_sample
from mmid.dataset.verify import release_problems, verify_release
from mmid.errors import MissingDependency

__all__ = ["Release", "open_release", "read_npz", "read_sample", "release_problems",
           "verify_release"]

_TORCH_NAMES = ("ReleaseDataset", "collate", "SampleKey", "MODALITIES")


def __getattr__(name: str) -> object:
    if name not in _TORCH_NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    try:
        torch_dataset = importlib.import_module("mmid.dataset.torch_dataset")
    except ModuleNotFoundError as exc:
        if (exc.name or "").split(".")[0] != "torch":
            raise
        raise MissingDependency(f"mmid.dataset.{name} needs torch, which is not installed: "
                                "pip install 'mmid[torch]'") from exc
    value = getattr(torch_dataset, name)
    globals()[name] = value
    return value
