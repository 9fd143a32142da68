"""The sample files: what one holds and how it is named (render writes them, export links them).

A sample is one depth time of one event camera. Its file ``{i:06d}.npz`` (:func:`sample_file_name`,
written by ``mmid.formats.npz.write_sample``) holds, in this order:

- the aligned members the export options name (``aligned``), from reproject's rows
  (``mmid.formats.aligned_layout``, :data:`ALIGNED_DTYPES`), in :data:`STORED_DTYPES`: ``depth``
  uint32 ``(H, W)``, the depth in the camera's frame in steps of :data:`DEPTH_STEP_M` (0.1 mm;
  0 = invalid), which :func:`depth_metres` turns into float32 metres; ``rgb`` uint8
  ``(H, W, 3)``, 0 where no source pixel;
- the representations :data:`REPRESENTATIONS` the export options name, in that order, each in
  :data:`DTYPES` and the shape :func:`frame_shape` gives: ``acc`` int8 {-1, 0, 1}, ``sae``
  float32, ``behi`` uint8, ``tencode`` uint8 ``(H, W, 3)`` RGB, ``eros`` uint8, ``voxel``
  float32 ``(B, H, W)``. :data:`CONVENTIONS` says exactly what each value means. The
  :data:`SPARSE` ones the options name (``sparse``, by default all five) are stored at their
  support: before the first representation, ``support`` uint32 ``(n,)`` lists the flat pixel
  indices (``y * W + x``, ascending) where any of them holds a non-zero bit and ``frame_shape``
  int64 ``[H, W]`` the frame; each such member then holds its values there, ``(n,)``
  (``tencode`` ``(n, 3)``, ``voxel`` ``(B, n)``), and is zero everywhere else.
  :func:`loaded_members` renders them dense again, bit for bit.

A floating-point representation may be stored in another float dtype (``dtypes``); members named
in ``deflate`` are deflated at ``deflate_level``, the others stored. :func:`sample_options`
normalises those export options (:data:`SAMPLE_DEFAULTS`' keys), so settings that change no
byte never make the files differ.

The render directory (``work/{rec}/render/``, :class:`RenderLayout`) holds per camera
``{cam}/{i:06d}.npz``, ``{cam}/files.json`` (size, sha256 and members of each file, computed
while writing) and ``{cam}/meta.json``: ``camera``, ``width``, ``height``, ``samples``,
``window_us``, ``window_us_configured``, ``representations`` (dtype, ``(N, ...)`` shape and
convention of each, :func:`stored_convention`), ``members`` (dtype and shape of every member,
as stored: a sparse member's ``n`` is null), ``sample_options``, ``aligned_index_sha256``
(the aligned ``samples.parquet`` the files were made from), ``conventions``, ``tencode_channels``, ``parameters``,
``t_end_us``, ``window_events``, ``events_read``.

In a release the files are ``samples/{cam}/{i:06d}.npz``; ``samples/{cam}.json`` describes
them with :data:`SAMPLE_META_FIELDS`: ``camera``, ``count``, ``members`` (render's),
``deflated`` (the members deflated), ``sparse`` (the members stored at their support),
``camera_model`` (``width``, ``height``, ``K``, ``D``),
``T_cam_ref``, ``render`` (render's meta.json less its per-sample and work-only fields, with
``representation_conventions``) and ``time_base``.

numpy and the standard library only: ``mmid.dataset`` reads these names.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmid.errors import ConfigError, ReleaseCorrupt, RenderInputError

REPRESENTATIONS = ("acc", "sae", "behi", "tencode", "eros", "voxel")

# What reproject writes (work/{rec}/aligned/), and what a sample file stores of it.
ALIGNED_DTYPES = {"depth": np.float32, "rgb": np.uint8}
STORED_DTYPES = {"depth": np.uint32, "rgb": np.uint8}

# The stored depth's step. The D435i measures in 1 mm steps (z16, depth scale 0.001), so 0.1 mm
# keeps every reprojected value to within 0.05 mm; as integers, the depth deflates to about
# a third of what float32 metres did (their mantissas are noise to deflate). uint32 because
# uint16 would end at 6.5535 m, short of a corridor's far wall.
DEPTH_STEP_M = 1e-4
DEPTH_STEPS_PER_M = 10_000

# The representations that are mostly empty in a window (events touch a few percent of the
# pixels). A file stores them at their support, the pixels where any of them is not zero:
# deflating their zeros was three quarters of the render stage at the EVK4's resolution.
SPARSE = ("acc", "sae", "behi", "tencode", "voxel")
SUPPORT, FRAME_SHAPE = "support", "frame_shape"
STORAGE_MEMBERS = (SUPPORT, FRAME_SHAPE)

DTYPES = {"acc": np.int8, "sae": np.float32, "behi": np.uint8, "tencode": np.uint8,
          "eros": np.uint8, "voxel": np.float32}

# What a sample file holds: the export options that decide it (render writes the files).
SAMPLE_DEFAULTS: dict = {
    "aligned": ["depth", "rgb"],
    "representations": list(REPRESENTATIONS),
    "dtypes": {},
    "sparse": list(SPARSE),
    # Every member deflated: the dense depth (integer steps), rgb and eros deflate to 25-50%,
    # which a seed-scale release needs to fit its disk (issue 21); the sparse ones' values
    # and their support deflate to about half.
    "deflate": ["depth", "rgb", "acc", "sae", "behi", "tencode", "eros", "voxel"],
    "deflate_level": 1,
}

CONVENTIONS = {
    "depth": "uint32 (N,H,W): depth along the camera's optical axis in steps of 0.1 mm, "
             "0 = invalid; metres = the float32 nearest to value / 10000 "
             "(mmid.formats.sample_layout.depth_metres; mmid.dataset returns that)",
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
    "support": "uint32 (n,): flat pixel indices y * W + x, ascending, where any sparse member "
               "holds a non-zero bit; each sparse member stores its values there ((n,), "
               "tencode (n,3), voxel (B,n)) and is 0 elsewhere (frame_shape int64 [H, W]); "
               "mmid.dataset gives them dense",
}

# The fields of a release's samples/{cam}.json, in the order export writes them.
SAMPLE_META_FIELDS = ("camera", "count", "members", "deflated", "sparse", "camera_model",
                      "T_cam_ref",
                      "render", "time_base")

FILES_JSON, META_JSON, SAMPLES_TABLE = "files.json", "meta.json", "samples.parquet"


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

    def samples(self, cam: str) -> Path:
        """The aligned samples' table the files were rendered from, copied from reproject's
        (``aligned_layout``): export reads it here, so the aligned arrays can go once render
        has read them."""
        return self.root / cam / SAMPLES_TABLE


def depth_steps(depth_m: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Depth in metres (float, 0 = invalid) as the stored uint32 steps of 0.1 mm.

    Rounded half to even in float64, so a value is within 0.05 mm of its step. A negative,
    non-finite or too-large depth is refused: a sample holds what can be told apart from
    "invalid" exactly.
    """
    d = np.asarray(depth_m, dtype=np.float64)
    limit = (2**32 - 0.5) * DEPTH_STEP_M  # the largest that rounds to a uint32
    # min and max carry a NaN through, so two reductions check every value
    if d.size and not (d.min() >= 0 and d.max() < limit):
        bad = d[~(np.isfinite(d) & (d >= 0) & (d < limit))]
        raise RenderInputError(f"depth holds {bad.size} values that are not metres >= 0 "
                               f"(first {bad.flat[0]!r})")
    steps = np.rint(d * DEPTH_STEPS_PER_M)
    if out is None:
        return steps.astype(np.uint32)
    np.copyto(out, steps, casting="unsafe")
    return out


def depth_metres(stored: np.ndarray) -> np.ndarray:
    """A sample's ``depth`` member as float32 metres (0 = invalid).

    The stored uint32 steps become the float32 nearest to ``steps / 10000`` (one correctly
    rounded float32 division: the same bits on every machine; exact below 2**24 steps,
    1677.7216 m, where a step's float32 is still the step itself); a float member (releases made
    before the depth was quantised) is returned as it is.
    """
    a = np.asarray(stored)
    if a.dtype.kind == "f":
        return a
    if a.dtype != np.uint32:
        raise ReleaseCorrupt(f"a sample's depth is uint32 steps of 0.1 mm or float metres, "
                             f"not {a.dtype}")
    return np.divide(a, np.float32(DEPTH_STEPS_PER_M), dtype=np.float32)


def support_of(frames: dict[str, np.ndarray], height: int, width: int) -> np.ndarray:
    """The flat pixel indices (uint32, ascending) where any of ``frames`` (sparse members, dense
    as rendered) holds a bit that is not zero: outside them every one of them is all zeros.

    Bits, not values: a -0.0 is kept where it is, so the dense arrays come back bit for bit.
    """
    hit = np.zeros(height * width, bool)
    for name, a in frames.items():
        bits = np.ascontiguousarray(a).view(np.dtype(f"u{a.dtype.itemsize}"))
        # OR-ing the planes, then one comparison: numpy's any() along an axis of these
        # shapes took 30 ms an EVK4 sample, this 6
        if name == "tencode":
            b = bits.reshape(-1, 3)
            plane = b[:, 0] | b[:, 1] | b[:, 2]
        elif name == "voxel":
            b = bits.reshape(bits.shape[0], -1)
            plane = b[0].copy()
            for k in range(1, b.shape[0]):
                plane |= b[k]
        else:
            plane = bits.reshape(-1)
        hit |= plane != 0
    return np.flatnonzero(hit).astype(np.uint32)


def at_support(name: str, frame: np.ndarray, support: np.ndarray) -> np.ndarray:
    """Sparse member ``name``'s values at ``support``: ``(n,)``, tencode ``(n, 3)``, voxel
    ``(B, n)``."""
    if name == "tencode":
        return frame.reshape(-1, 3)[support]
    if name == "voxel":
        return frame.reshape(frame.shape[0], -1)[:, support]
    return frame.reshape(-1)[support]


def support_shape(name: str, n: int | None, bins: int) -> tuple:
    """The shape sparse member ``name`` is stored in at a support of ``n`` pixels."""
    if name == "tencode":
        return (n, 3)
    if name == "voxel":
        return (bins, n)
    return (n,)


def from_support(name: str, values: np.ndarray, support: np.ndarray,
                 frame_shape: np.ndarray) -> np.ndarray:
    """The dense frame of sparse member ``name``: ``values`` at ``support``, zeros elsewhere."""
    h, w = (int(v) for v in frame_shape)
    if h < 0 or w < 0:
        raise ReleaseCorrupt(f"frame_shape {[h, w]} is not a frame's")
    if support.ndim != 1 or support.dtype.kind != "u":
        raise ReleaseCorrupt(f"the support is {support.dtype}{list(support.shape)}, not flat "
                             "unsigned pixel indices")
    if support.size and (int(support[-1]) >= h * w or np.any(support[1:] <= support[:-1])):
        raise ReleaseCorrupt(f"member {name!r}: its support is not ascending pixels of a "
                             f"{w}x{h} frame (last {int(support[-1])})")
    want = support_shape(name, support.size, values.shape[0] if values.ndim == 2 else -1)
    if values.shape != want:
        raise ReleaseCorrupt(f"member {name!r}: {list(values.shape)} values for "
                             f"{support.size} support pixels")
    if name == "tencode":
        out = np.zeros((h * w, 3), values.dtype)
        out[support] = values
        return out.reshape(h, w, 3)
    if name == "voxel":
        out = np.zeros((values.shape[0], h * w), values.dtype)
        out[:, support] = values
        return out.reshape(values.shape[0], h, w)
    out = np.zeros(h * w, values.dtype)
    out[support] = values
    return out.reshape(h, w)


def compact_members(members: dict[str, np.ndarray], sparse: list[str]) -> dict[str, np.ndarray]:
    """A sample's members as its file stores them: the ``sparse`` ones at their common support
    (:data:`SUPPORT` and :data:`FRAME_SHAPE` placed before the first representation)."""
    sparse = [m for m in sparse if m in members]
    if not sparse:
        return members
    first = members[sparse[0]]
    height, width = first.shape[:2] if sparse[0] == "tencode" else first.shape[-2:]
    support = support_of({m: members[m] for m in sparse}, height, width)
    out: dict[str, np.ndarray] = {}
    for name, a in members.items():
        if name in REPRESENTATIONS and SUPPORT not in out:
            out[SUPPORT] = support
            out[FRAME_SHAPE] = np.array([height, width], np.int64)
        out[name] = at_support(name, a, support) if name in sparse else a
    return out


def deflated_members(opts: dict) -> list[str]:
    """The members a file of the (normalised) sample options ``opts`` deflates: those
    ``deflate`` names, and the support with the sparse members' values where they are."""
    sparse_deflated = set(opts["sparse"]) & set(opts["deflate"])
    return [*opts["deflate"], *([SUPPORT] if sparse_deflated else [])]


def stored_members(files: list[str], names: list[str] | None) -> list[str]:
    """The members to read from a sample file holding ``files`` for the arrays ``names``
    (None: every array): the sparse ones bring their support with them."""
    want = [m for m in files if m not in STORAGE_MEMBERS] if names is None else list(names)
    if SUPPORT in files and any(m in SPARSE or m in STORAGE_MEMBERS for m in want):
        want += [m for m in STORAGE_MEMBERS if m not in want]
    return want


def loaded_members(arrays: dict[str, np.ndarray],
                   names: list[str] | None = None) -> dict[str, np.ndarray]:
    """A sample file's members (``stored_members``' choice) as a reader hands them out, the
    arrays ``names`` (None: all but the support): the depth in float32 metres, the sparse
    members dense again, the others as stored."""
    out = dict(arrays)
    if "depth" in out:
        out["depth"] = depth_metres(out["depth"])
    if (SUPPORT in out) != (FRAME_SHAPE in out):
        raise ReleaseCorrupt(f"a sample's {SUPPORT!r} and {FRAME_SHAPE!r} come together; it "
                             f"has only {SUPPORT if SUPPORT in out else FRAME_SHAPE!r}")
    if SUPPORT in out:
        support, shape = out[SUPPORT], out[FRAME_SHAPE]
        if shape.shape != (2,) or shape.dtype.kind not in "iu":
            raise ReleaseCorrupt(f"a sample's {FRAME_SHAPE!r} is {shape.dtype}"
                                 f"{list(shape.shape)}, not (height, width)")
        for m in SPARSE:
            if m in out:
                out[m] = from_support(m, out[m], support, shape)
    keep = [m for m in out if m not in STORAGE_MEMBERS] if names is None else names
    return {m: out[m] for m in keep}


def load_sample(path: Path, names: list[str] | None = None) -> dict[str, np.ndarray]:
    """``loaded_members`` of the sample file ``path``, read by ``numpy.load``; a damaged one
    raises ReleaseCorrupt naming it (``mmid.dataset.read_sample`` reads faster, CRC-checked)."""
    with np.load(path) as z:
        try:
            return loaded_members({m: z[m] for m in stored_members(z.files, names)}, names)
        except ReleaseCorrupt as exc:
            raise ReleaseCorrupt(f"{path}: {exc}") from None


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
    bad = [a for a in opts["aligned"] if a not in STORED_DTYPES]
    if bad:
        raise ConfigError(f"export.aligned: unknown {bad} (choose from {list(ALIGNED_DTYPES)})")
    have = {**STORED_DTYPES, **DTYPES}
    unknown = [m for m in opts["deflate"] if m not in have]
    if unknown:
        raise ConfigError(f"export.deflate: {unknown} are not sample members "
                          f"(choose from {list(have)})")
    level = opts["deflate_level"]
    if level is None:  # normalised away (nothing deflated): options passed on again
        level = SAMPLE_DEFAULTS["deflate_level"]
    if isinstance(level, bool) or not isinstance(level, int) or level not in DEFLATE_LEVELS:
        raise ConfigError(f"export.deflate_level: {level!r} is not one of libdeflate's levels 1-12")
    not_sparse = [m for m in opts["sparse"] if m not in SPARSE]
    if not_sparse:
        raise ConfigError(f"export.sparse: {not_sparse} cannot be stored at their support "
                          f"(choose from {list(SPARSE)})")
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
            "sparse": [m for m in opts["representations"] if m in opts["sparse"]],
            "deflate": deflate, "deflate_level": level if deflate else None}
