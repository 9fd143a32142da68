"""The sample files: what one holds and how it is named (render writes them, export links them).

A sample is one depth time of one event camera. Its file ``{i:06d}.npz`` (:func:`sample_file_name`,
written by ``mmid.formats.npz.write_sample``) holds, in this order:

- the aligned members :data:`ALIGNED_DTYPES` the export options name (``aligned``): ``depth``
  float32 ``(H, W)`` metres in the camera's frame, 0 = invalid; ``rgb`` uint8 ``(H, W, 3)``, 0
  where no source pixel (reproject's rows, ``mmid.formats.aligned_layout``);
- the representations :data:`REPRESENTATIONS` the export options name, in that order, each in
  :data:`DTYPES` and the shape :func:`frame_shape` gives: ``acc`` int8 {-1, 0, 1}, ``sae``
  float32, ``behi`` uint8, ``tencode`` uint8 ``(H, W, 3)`` RGB, ``eros`` uint8, ``voxel``
  float32 ``(B, H, W)``. :data:`CONVENTIONS` says exactly what each value means.

A floating-point member may be stored in another float dtype (``dtypes``); members named in
``deflate`` are deflated at ``deflate_level``, the others stored. :func:`sample_options`
normalises those export options (:data:`SAMPLE_DEFAULTS`' keys), so settings that change no
byte never make the files differ.

The render directory (``work/{rec}/render/``, :class:`RenderLayout`) holds per camera
``{cam}/{i:06d}.npz``, ``{cam}/files.json`` (size, sha256 and members of each file, computed
while writing) and ``{cam}/meta.json``: ``camera``, ``width``, ``height``, ``samples``,
``window_us``, ``window_us_configured``, ``representations`` (dtype, ``(N, ...)`` shape and
convention of each, :func:`stored_convention`), ``members`` (dtype and shape of every member,
in file order), ``sample_options``, ``aligned_index_sha256`` (the aligned ``samples.parquet``
the files were made from), ``conventions``, ``tencode_channels``, ``parameters``,
``t_end_us``, ``window_events``, ``events_read``.

In a release the files are ``samples/{cam}/{i:06d}.npz``; ``samples/{cam}.json`` describes
them with :data:`SAMPLE_META_FIELDS`: ``camera``, ``count``, ``members`` (render's),
``deflated`` (the members deflated), ``camera_model`` (``width``, ``height``, ``K``, ``D``),
``T_cam_ref``, ``render`` (render's meta.json less its per-sample and work-only fields, with
``representation_conventions``) and ``time_base``.

numpy and the standard library only: ``mmid.dataset`` reads these names.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmid.errors import ConfigError

REPRESENTATIONS = ("acc", "sae", "behi", "tencode", "eros", "voxel")

ALIGNED_DTYPES = {"depth": np.float32, "rgb": np.uint8}

DTYPES = {"acc": np.int8, "sae": np.float32, "behi": np.uint8, "tencode": np.uint8,
          "eros": np.uint8, "voxel": np.float32}

# What a sample file holds: the export options that decide it (render writes the files).
SAMPLE_DEFAULTS: dict = {
    "aligned": ["depth", "rgb"],
    "representations": list(REPRESENTATIONS),
    "dtypes": {},
    # Mostly empty in a window (events touch ~5-10% of the pixels): deflated, they cost less
    # CPU than writing their zeros; depth, rgb and eros are dense and go stored.
    "deflate": ["acc", "sae", "behi", "tencode", "voxel"],
    "deflate_level": 1,
}

CONVENTIONS = {
    "window": "half-open [t_end - window_us, t_end); t_end = the sample's depth time (t_ref) "
              "mapped into this camera's clock, microseconds",
    "polarity": "ON = 1 / +1 / True, OFF = 0 / -1 / False",
    "latest_event": "largest t; same pixel and same t: the event that comes last in the store",
    "acc": "int8 (N,H,W): sign of the per-pixel sum of +1 (ON) / -1 (OFF), in {-1,0,1}",
    "sae": "float32 (N,H,W): (t_latest - t_start) / window_us, in [0,1); empty pixels 0",
    "behi": "uint8 (N,H,W): 1 where any event fell in the window, else 0",
    "tencode": "uint8 (N,H,W,3), channel order RGB: ON (0,G,255), OFF (255,G,0), empty (0,0,0); "
               "G = 255 (t_end - t_latest) / window_us rounded half up (exact integers)",
    "eros": "uint8 (N,H,W): EROS surface (robotology/event-driven EROS::update) just before "
            "t_end, never reset during the recording; k = side of the square, decay "
            "d = p^(1/k); float64 state rounded half to even",
    "voxel": "float32 (N,B,H,W): E2VID events_to_voxel_grid of the window's events (t0, dT from "
             "its first and last event, polarity -1/+1), not normalized "
             "(mmid.render.normalize_voxel_grid does E2VID's normalization)",
}

# The fields of a release's samples/{cam}.json, in the order export writes them.
SAMPLE_META_FIELDS = ("camera", "count", "members", "deflated", "camera_model", "T_cam_ref",
                      "render", "time_base")

FILES_JSON, META_JSON = "files.json", "meta.json"


def sample_file_name(i: int) -> str:
    """The file of sample ``i``: ``{i:06d}.npz``."""
    return f"{i:06d}.npz"


@dataclass(frozen=True)
class RenderLayout:
    """The paths of one recording's render directory ``root``."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    def camera_dir(self, cam: str) -> Path:
        return self.root / cam

    def sample(self, cam: str, i: int) -> Path:
        return self.root / cam / sample_file_name(i)

    def files(self, cam: str) -> Path:
        """Size, sha256 and members of each of the camera's sample files."""
        return self.root / cam / FILES_JSON

    def meta(self, cam: str) -> Path:
        """Window, conventions, parameters and members of the camera's sample files."""
        return self.root / cam / META_JSON


def frame_shape(name: str, width: int, height: int, bins: int) -> tuple[int, ...]:
    """The shape of one sample's representation ``name`` on a ``width x height`` sensor."""
    if name == "tencode":
        return (height, width, 3)
    if name == "voxel":
        return (bins, height, width)
    return (height, width)


def stored_convention(name: str, dtype: str) -> str:
    """The convention of representation ``name`` as stored in ``dtype`` (a numpy dtype name)."""
    if dtype == np.dtype(DTYPES[name]).name:
        return CONVENTIONS[name]
    return (f"{CONVENTIONS[name]}; stored as {dtype} (export.dtypes), so values are rounded "
            "to it (a value just below 1 may read as 1.0)")


def sample_options(export_options: dict | None, rendered: list[str]) -> dict:
    """The sample-file part of the export options, checked against what is rendered."""
    # Here, not at the top: mmid.formats.npz brings libdeflate, which a dataset user's
    # numpy + pyarrow install lacks, and only checking options needs it.
    from mmid.formats.npz import DEFLATE_LEVELS, check_cast

    opts = {k: (export_options or {}).get(k, v) for k, v in SAMPLE_DEFAULTS.items()}
    missing = [r for r in opts["representations"] if r not in rendered]
    if missing:
        raise ConfigError(f"export.representations: {missing} are not rendered "
                          f"(render.representations: {rendered})")
    bad = [a for a in opts["aligned"] if a not in ALIGNED_DTYPES]
    if bad:
        raise ConfigError(f"export.aligned: unknown {bad} (choose from {list(ALIGNED_DTYPES)})")
    have = {**ALIGNED_DTYPES, **DTYPES}
    unknown = [m for m in opts["deflate"] if m not in have]
    if unknown:
        raise ConfigError(f"export.deflate: {unknown} are not sample members "
                          f"(choose from {list(have)})")
    level = opts["deflate_level"]
    if level is None:  # normalised away (nothing deflated): options passed on again
        level = SAMPLE_DEFAULTS["deflate_level"]
    if isinstance(level, bool) or not isinstance(level, int) or level not in DEFLATE_LEVELS:
        raise ConfigError(f"export.deflate_level: {level!r} is not one of libdeflate's levels 1-12")
    for name, want in opts["dtypes"].items():
        if name not in have:
            raise ConfigError(f"export.dtypes: {name!r} is not a sample member")
        check_cast(name, np.dtype(have[name]), want)
    # Only the members a file holds, in its order; the level means nothing without one:
    # settings that change no byte must not make the files differ.
    stored = [*opts["aligned"], *opts["representations"]]
    deflate = [m for m in stored if m in opts["deflate"]]
    return {**opts, "aligned": list(opts["aligned"]),
            "representations": list(opts["representations"]), "dtypes": dict(opts["dtypes"]),
            "deflate": deflate, "deflate_level": level if deflate else None}
