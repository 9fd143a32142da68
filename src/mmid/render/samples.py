"""The sample files of one camera (``mmid.formats.sample_layout``): the aligned rows of each
sample, then its representations, written as the streaming pass finishes each window.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mmid.errors import RenderInputError, RenderInputMissing
from mmid.formats.npy import NpyRows
from mmid.formats.npz import cast_member, write_sample
from mmid.formats.sample_layout import (
    DTYPES,
    FRAME_SHAPE,
    STORED_DTYPES,
    SUPPORT,
    compact_members,
    deflated_members,
    depth_steps,
    frame_shape,
    sample_file_name,
    support_shape,
)
from mmid.progress import Phases


class SampleWriter:
    """One camera's sample files, written as the streaming pass finishes each window.

    ``aligned``: the reprojected arrays by member name (one row per sample), read row by row
    into reused buffers. Calling it with a sample's rendered frames writes ``{i:06d}.npz``.
    """

    def __init__(self, cam_dir: Path, aligned: dict[str, NpyRows], opts: dict) -> None:
        self.cam_dir, self.aligned, self.opts = cam_dir, aligned, opts
        self.buffers = {name: np.empty(rows.shape[1:], rows.dtype)
                        for name, rows in aligned.items()}
        self.depth_steps = (np.empty(aligned["depth"].shape[1:], STORED_DTYPES["depth"])
                            if "depth" in aligned else None)
        self.entries: dict[str, dict] = {}
        self.deflate = deflated_members(opts)
        # where a sample file's time goes, for the stage's log (Phases.log)
        self.phases = Phases()

    def __call__(self, i: int, frames: dict[str, np.ndarray]) -> None:
        self.phases.start()
        members = {name: rows.row(i, self.buffers[name]) for name, rows in self.aligned.items()}
        self.phases.mark("read aligned rows")
        if "depth" in members:
            try:
                members["depth"] = depth_steps(members["depth"], out=self.depth_steps)
            except RenderInputError as exc:
                raise RenderInputError(f"{self.aligned['depth'].path}: sample {i}: {exc}") \
                    from None
        members.update((r, frames[r]) for r in self.opts["representations"])
        members = {name: cast_member(name, a, self.opts["dtypes"])
                   for name, a in members.items()}
        members = compact_members(members, self.opts["sparse"])
        self.phases.mark("depth steps, casts, support")
        name = sample_file_name(i)
        self.entries[name] = write_sample(self.cam_dir / name, members, self.deflate,
                                          self.opts["deflate_level"] or 1)
        self.phases.mark("deflate, checksums, write")


def sample_members(aligned: dict[str, NpyRows], width: int, height: int, bins: int,
                   opts: dict) -> dict[str, dict]:
    """The dtype and shape of every member of a camera's sample files, in file order."""
    kinds = {a: (STORED_DTYPES[a], rows.shape[1:]) for a, rows in aligned.items()}
    sparse = [r for r in opts["representations"] if r in opts["sparse"]]
    if sparse:  # their length is the sample's support, null here
        kinds[SUPPORT] = (np.uint32, [None])
        kinds[FRAME_SHAPE] = (np.int64, [2])
    for r in opts["representations"]:
        shape = support_shape(r, None, bins) if r in sparse else frame_shape(r, width, height,
                                                                            bins)
        kinds[r] = (DTYPES[r], shape)
    return {name: {"dtype": np.dtype(opts["dtypes"].get(name, dt)).name,
                   "shape": [None if v is None else int(v) for v in shape]}
            for name, (dt, shape) in kinds.items()}


def open_aligned(aligned_dir: Path | None, names: list[str], n: int) -> dict[str, NpyRows]:
    """The reprojected arrays of one camera (``{name}.npy`` in ``aligned_dir``, as
    ``mmid.formats.aligned_layout`` names them), checked to hold ``n`` samples."""
    if aligned_dir is None:
        return {}
    rows: dict[str, NpyRows] = {}
    try:
        for name in names:
            path = Path(aligned_dir) / f"{name}.npy"
            if not path.exists():
                raise RenderInputMissing(f"{path}: {name!r} is configured for the sample files "
                                         "but missing")
            rows[name] = NpyRows(path)
            if rows[name].shape[0] != n:
                raise RenderInputError(f"{path}: {rows[name].shape[0]} samples, the sync's "
                                       f"sample times give {n}")
    except BaseException:
        for r in rows.values():
            r.close()
        raise
    return rows
