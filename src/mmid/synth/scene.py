"""Procedural indoor scenes and a vectorised (numba) ray caster.

A scene is the inside of an axis-aligned room (walls, floor, ceiling) plus axis-aligned boxes:
furniture, doors and posters (thin boxes against a wall). Every surface carries a procedural
texture with content across spatial frequencies (multi-octave filtered noise plus structure such
as floor tiles, ceiling panels, door frames), sampled trilinearly from a mip pyramid so that a
distant surface is low-passed the way optics and pixel area low-pass it: events then follow
texture and motion, not aliasing.

World frame (trajectory.py): x right, y down, z forward; the floor is at y = +1.2 (the rig's
head height) and the ceiling above it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage

TEX_SIZE = 512
N_LEVELS = 7
FLOOR_Y = 1.2

# texture ids
PLASTER, TILES, CEILING, CARDBOARD, DOOR, POSTER, WOOD = range(7)
N_TEX = 7


@dataclass(frozen=True)
class Scene:
    """A room and its boxes, with per-surface texture parameters (room faces first)."""

    environment: str
    room: np.ndarray  # (6,) xmin xmax ymin ymax zmin zmax
    boxes: np.ndarray  # (M, 6) same layout
    surf_tex: np.ndarray  # (6 + M,) int32 texture id
    surf_texel: np.ndarray  # (6 + M,) metres per texel
    surf_offset: np.ndarray  # (6 + M, 2) texture-coordinate offsets (metres)
    surf_tint: np.ndarray  # (6 + M, 3) RGB tint of the albedo
    surf_albedo: np.ndarray  # (6 + M,) mean albedo
    textures: np.ndarray  # flat float32 mip pyramids, (N_TEX, pyramid_len)
    level_offset: np.ndarray  # (N_LEVELS,) start of each level in a pyramid
    illumination: float

    @property
    def n_surfaces(self) -> int:
        return 6 + len(self.boxes)


# ----------------------------------------------------------------------------- textures

def octave_noise(rng: np.random.Generator, size: int, sigmas: tuple[float, ...],
                  slope: float = 0.8, aspect: float = 1.0) -> np.ndarray:
    """Zero-mean, unit-std periodic noise summed over Gaussian scales (a pink-ish spectrum)."""
    out = np.zeros((size, size))
    for s in sigmas:
        n = rng.standard_normal((size, size))
        f = ndimage.gaussian_filter(n, (s * aspect, s), mode="wrap")
        f /= f.std() + 1e-12
        out += f * s**slope
    return out / (out.std() + 1e-12)


def _grid_lines(size: int, period: int, width: int) -> np.ndarray:
    i = np.arange(size)
    line = ((i % period) < width).astype(np.float64)
    return np.maximum(line[None, :], line[:, None])


def make_textures(rng: np.random.Generator, contrast: float) -> np.ndarray:
    """(N_TEX, S, S) albedo variations around 0 (the surface adds its mean albedo)."""
    s = TEX_SIZE
    tex = np.zeros((N_TEX, s, s))
    tex[PLASTER] = 0.10 * octave_noise(rng, s, (1, 3, 8, 24, 64))
    # Floor tiles of 64 texels, each its own shade, grout lines and speckle.
    shades = rng.normal(0, 0.08, (s // 64, s // 64))
    tiles = np.kron(shades, np.ones((64, 64)))
    tex[TILES] = tiles + 0.07 * octave_noise(rng, s, (0.7, 2, 5)) - 0.25 * _grid_lines(s, 64, 2)
    # Ceiling panels with dark frames and a few bright light fixtures.
    ceil = 0.04 * octave_noise(rng, s, (1, 4)) - 0.2 * _grid_lines(s, 128, 3)
    ceil[16:48, 32:224] += 0.35
    ceil[272:304, 288:480] += 0.35
    tex[CEILING] = ceil
    tape = np.zeros((s, s))
    tape[:, 240:272] = 0.12
    tex[CARDBOARD] = 0.09 * octave_noise(rng, s, (1, 2, 6, 20), aspect=3.0) + tape
    # Door: wood grain stretched along v (vertical) with a dark frame and a handle.
    door = 0.12 * octave_noise(rng, s, (1, 3, 10), aspect=6.0)
    door -= 0.25 * _grid_lines(s, 256, 6)
    door[240:256, 60:80] -= 0.4
    tex[DOOR] = door
    # Posters: large high-contrast blobs plus text-like bars.
    blobs = np.tanh(3 * octave_noise(rng, s, (6, 16, 40)))
    bars = (rng.random((s // 16, s // 4)) < 0.3).astype(np.float64)
    bars = np.kron(bars, np.ones((16, 4)))
    bars[np.arange(s) % 16 >= 8] = 0
    tex[POSTER] = 0.3 * blobs - 0.35 * bars
    tex[WOOD] = 0.1 * octave_noise(rng, s, (1, 2, 6), aspect=8.0)
    return tex * contrast


def build_pyramids(tex: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat mip pyramids: level l is the texture low-passed and decimated by 2**l."""
    sizes = [TEX_SIZE >> lv for lv in range(N_LEVELS)]
    offsets = np.cumsum([0] + [sz * sz for sz in sizes[:-1]]).astype(np.int64)
    total = int(offsets[-1] + sizes[-1] ** 2)
    out = np.zeros((tex.shape[0], total), dtype=np.float32)
    for t in range(tex.shape[0]):
        level = tex[t]
        for lv, sz in enumerate(sizes):
            if lv > 0:
                level = ndimage.gaussian_filter(level, 0.8, mode="wrap")
                level = 0.25 * (level[0::2, 0::2] + level[1::2, 0::2]
                                + level[0::2, 1::2] + level[1::2, 1::2])
            out[t, offsets[lv]:offsets[lv] + sz * sz] = level.ravel()
    return out, offsets


# ----------------------------------------------------------------------------- layouts

def _add(boxes: list, attrs: list, box: tuple, tex: int, albedo: float, tint: tuple,
         texel: float = 0.01) -> None:
    boxes.append(box)
    attrs.append((tex, albedo, tint, texel))


def _wall_items(rng: np.random.Generator, boxes: list, attrs: list, room: np.ndarray,
                z_from: float, z_to: float, spacing: float) -> None:
    """Doors and posters along the two side walls."""
    x0, x1 = room[0], room[1]
    for side, xw in ((0, x0), (1, x1)):
        z = z_from + rng.uniform(0, spacing)
        while z < z_to - 1.0:
            if rng.random() < 0.55:
                w, depth = 0.9, 0.04
                xa, xb = (xw, xw + depth) if side == 0 else (xw - depth, xw)
                tint = tuple(rng.uniform(0.6, 1.0, 3))
                _add(boxes, attrs, (xa, xb, FLOOR_Y - 2.05, FLOOR_Y, z, z + w), DOOR,
                     rng.uniform(0.35, 0.6), tint)
                z += w
            else:
                w, depth = rng.uniform(0.5, 1.0), 0.01
                xa, xb = (xw, xw + depth) if side == 0 else (xw - depth, xw)
                top = FLOOR_Y - rng.uniform(1.4, 1.9)
                _add(boxes, attrs, (xa, xb, top, top + w * 1.3, z, z + w), POSTER,
                     rng.uniform(0.5, 0.7), tuple(rng.uniform(0.4, 1.0, 3)), 0.004)
                z += w
            z += rng.uniform(0.6, spacing)


def _floor_boxes(rng: np.random.Generator, boxes: list, attrs: list, n: int,
                 x_range: tuple, z_range: tuple, lane: tuple, size: tuple, height: tuple,
                 tex: int) -> None:
    """n boxes on the floor, none in the robot's lane (lane = (x_lo, x_hi))."""
    tries = 0
    while n > 0 and tries < 200:
        tries += 1
        w, d = rng.uniform(*size), rng.uniform(*size)
        h = rng.uniform(*height)
        x = rng.uniform(x_range[0], x_range[1] - w)
        z = rng.uniform(z_range[0], z_range[1] - d)
        if x + w > lane[0] and x < lane[1]:
            continue
        tint = (0.8, 0.62, 0.4) if tex == CARDBOARD else tuple(rng.uniform(0.5, 1.0, 3))
        _add(boxes, attrs, (x, x + w, FLOOR_Y - h, FLOOR_Y, z, z + d), tex,
             rng.uniform(0.35, 0.65), tint)
        n -= 1


# The far wall of each room (z, m), as make_scene builds it; the walk must stop short of it.
FAR_WALL_Z = {"corridor": 25.0, "classroom": 7.5, "office": 5.0}


def make_scene(rng: np.random.Generator, environment: str, illumination: float,
               texture_contrast: float) -> Scene:
    """The room of ``environment`` with furniture drawn from ``rng``."""
    boxes: list = []
    attrs: list = []
    if environment == "corridor":
        room = np.array([-1.1, 1.1, FLOOR_Y - 2.6, FLOOR_Y, -1.0, FAR_WALL_Z["corridor"]])
        _wall_items(rng, boxes, attrs, room, 0.0, 24.0, 2.5)
        _floor_boxes(rng, boxes, attrs, 5, (-1.1, 1.1), (2.0, 24.0), (-0.55, 0.55),
                     (0.3, 0.5), (0.3, 0.7), CARDBOARD)
    elif environment == "classroom":
        room = np.array([-3.5, 4.0, FLOOR_Y - 3.0, FLOOR_Y, -1.0, FAR_WALL_Z["classroom"]])
        for row in range(4):
            z = 0.8 + 1.4 * row
            for x in (-3.0, -1.6, 1.6, 2.8):
                _add(boxes, attrs, (x, x + 1.1, FLOOR_Y - 0.72, FLOOR_Y, z, z + 0.55), WOOD,
                     rng.uniform(0.45, 0.6), (0.85, 0.7, 0.5))
        # Whiteboard on the front wall and a poster row on the left.
        _add(boxes, attrs, (-2.0, 2.0, FLOOR_Y - 2.2, FLOOR_Y - 0.9, 7.49, 7.5), POSTER,
             0.75, (1.0, 1.0, 1.0), 0.006)
        _wall_items(rng, boxes, attrs, room, 0.0, 7.0, 1.5)
    else:
        room = np.array([-2.2, 2.5, FLOOR_Y - 2.7, FLOOR_Y, -0.8, FAR_WALL_Z["office"]])
        _floor_boxes(rng, boxes, attrs, 3, (-2.2, 2.5), (0.5, 5.0), (-0.8, 0.5),
                     (0.6, 1.2), (0.7, 0.78), WOOD)
        _floor_boxes(rng, boxes, attrs, 3, (-2.2, 2.5), (0.5, 5.0), (-0.8, 0.5),
                     (0.4, 0.6), (1.4, 1.9), CARDBOARD)
        _add(boxes, attrs, (-1.0, 0.6, FLOOR_Y - 2.0, FLOOR_Y - 0.9, 4.99, 5.0), POSTER,
             0.6, tuple(rng.uniform(0.5, 1.0, 3)), 0.005)
        _wall_items(rng, boxes, attrs, room, 0.0, 4.5, 1.2)
    room_attrs = [(PLASTER, 0.62, (0.95, 0.93, 0.88), 0.01),
                  (PLASTER, 0.6, (0.9, 0.93, 0.95), 0.01),
                  (CEILING, 0.8, (1.0, 1.0, 1.0), 0.005),
                  (TILES, 0.45, (0.75, 0.72, 0.7), 0.008),
                  (PLASTER, 0.55, (0.9, 0.9, 0.9), 0.01),
                  (PLASTER, 0.58, (0.85, 0.9, 0.85), 0.01)]
    all_attrs = room_attrs + attrs
    tex = make_textures(rng, float(texture_contrast))
    pyr, offsets = build_pyramids(tex)
    n = len(all_attrs)
    return Scene(
        environment=environment,
        room=room.astype(np.float64),
        boxes=np.array(boxes, dtype=np.float64).reshape(-1, 6),
        surf_tex=np.array([a[0] for a in all_attrs], dtype=np.int32),
        surf_texel=np.array([a[3] for a in all_attrs], dtype=np.float64),
        surf_offset=rng.uniform(0, 5.0, (n, 2)),
        surf_tint=np.array([a[2] for a in all_attrs], dtype=np.float64),
        surf_albedo=np.array([a[1] for a in all_attrs], dtype=np.float64),
        textures=pyr,
        level_offset=offsets,
        illumination=float(illumination),
    )


# ----------------------------------------------------------------------------- ray casting

@numba.njit(cache=True, inline="always")
def _bilinear(tex: np.ndarray, off: int, size: int, u: float, v: float) -> float:
    u = u - 0.5
    v = v - 0.5
    iu = int(np.floor(u))
    iv = int(np.floor(v))
    fu = u - iu
    fv = v - iv
    m = size - 1
    u0 = iu & m
    v0 = iv & m
    u1 = (iu + 1) & m
    v1 = (iv + 1) & m
    a = tex[off + v0 * size + u0]
    b = tex[off + v0 * size + u1]
    c = tex[off + v1 * size + u0]
    d = tex[off + v1 * size + u1]
    return (a * (1 - fu) + b * fu) * (1 - fv) + (c * (1 - fu) + d * fu) * fv


@numba.njit(cache=True, inline="always")
def _bump(x: float) -> float:
    """A smooth periodic bump in [0, 1] (16 f^2 (1 - f)^2 of the fractional part): cheap cos."""
    f = x - np.floor(x)
    g = f * (1.0 - f)
    return 16.0 * g * g


@numba.njit(cache=True, inline="always")
def _face_uv(axis: int, x: float, y: float, z: float) -> tuple[float, float]:
    """Texture coordinates on a face whose normal is along ``axis``."""
    if axis == 0:
        return z, y
    if axis == 1:
        return x, z
    return x, y


# Rays per chunk of the ray loop: a chunk's rays are neighbours in an image row, so most boxes'
# rectangles miss the whole chunk and are left out of its rays' loops at once.
_CHUNK = 64


# Rays are independent: the loop over chunks of them runs on numba's threads
# (``numba.set_num_threads``; a Snakemake job sets its own threads). Each ray's arithmetic is
# the same whatever the thread count, so the bytes are too (tests/synth/test_synth_units.py).
@numba.njit(cache=True, error_model="numpy", fastmath=True, parallel=True)
def _cast(origin, rot, rays, focal, room, boxes, rects, surf_tex, surf_texel, surf_offset,
          surf_albedo, textures, level_offset, illumination, shade, part_rot, part_centre,
          part_half, part_rects, depth_out, grey_out, sid_out):
    n = rays.shape[0]
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    nb = boxes.shape[0]
    n_parts = part_rot.shape[0]
    n_levels = level_offset.shape[0]
    # Box slabs relative to the camera, once per view.
    rel = np.empty((nb, 6))
    for b in range(nb):
        for k in range(6):
            rel[b, k] = boxes[b, k] - origin[k // 2]
    # Oriented boxes (people): the camera's origin in each box's own frame, once per view.
    rel_part = np.empty((n_parts, 3))
    for q in range(n_parts):
        for k in range(3):
            rel_part[q, k] = (part_rot[q, 0, k] * (origin[0] - part_centre[q, 0])
                              + part_rot[q, 1, k] * (origin[1] - part_centre[q, 1])
                              + part_rot[q, 2, k] * (origin[2] - part_centre[q, 2]))
    for c in numba.prange(n_chunks):
        i_lo = c * _CHUNK
        i_hi = min(n, i_lo + _CHUNK)
        # (from the first ray, not infinities: fastmath may assume there are none)
        x_lo = x_hi = rays[i_lo, 0]
        y_lo = y_hi = rays[i_lo, 1]
        for i in range(i_lo + 1, i_hi):
            x_lo = min(x_lo, rays[i, 0])
            x_hi = max(x_hi, rays[i, 0])
            y_lo = min(y_lo, rays[i, 1])
            y_hi = max(y_hi, rays[i, 1])
        # The boxes and parts whose rectangle can hold one of the chunk's rays, in their order;
        # each ray still tests its own (the same test, so the same hits as without chunks).
        cand = np.empty(nb, dtype=np.int64)
        n_cand = 0
        for b in range(nb):
            if not (x_hi < rects[b, 0] or x_lo > rects[b, 1] or y_hi < rects[b, 2]
                    or y_lo > rects[b, 3]):
                cand[n_cand] = b
                n_cand += 1
        cand_q = np.empty(n_parts, dtype=np.int64)
        n_cand_q = 0
        for q in range(n_parts):
            if not (x_hi < part_rects[q, 0] or x_lo > part_rects[q, 1]
                    or y_hi < part_rects[q, 2] or y_lo > part_rects[q, 3]):
                cand_q[n_cand_q] = q
                n_cand_q += 1
        for i in range(i_lo, i_hi):
            _cast_ray(i, origin, rot, rays, focal, room, rel, rects, cand, n_cand, surf_tex,
                      surf_texel, surf_offset, surf_albedo, textures, level_offset,
                      illumination, shade, part_rot, rel_part, part_half, part_rects, cand_q,
                      n_cand_q, nb, n_levels, depth_out, grey_out, sid_out)


@numba.njit(cache=True, error_model="numpy", fastmath=True, inline="always")
def _cast_ray(i, origin, rot, rays, focal, room, rel, rects, cand, n_cand, surf_tex, surf_texel,
              surf_offset, surf_albedo, textures, level_offset, illumination, shade, part_rot,
              rel_part, part_half, part_rects, cand_q, n_cand_q, nb, n_levels, depth_out,
              grey_out, sid_out):
    """One ray: the nearest hit among the room, the candidate boxes and parts, and its shade."""
    rx, ry, rz = rays[i, 0], rays[i, 1], rays[i, 2]
    d0 = rot[0, 0] * rx + rot[0, 1] * ry + rot[0, 2] * rz
    d1 = rot[1, 0] * rx + rot[1, 1] * ry + rot[1, 2] * rz
    d2 = rot[2, 0] * rx + rot[2, 1] * ry + rot[2, 2] * rz
    i0, i1, i2 = 1.0 / d0, 1.0 / d1, 1.0 / d2
    # Leaving the room: the nearest wall in the ray's direction along each axis.
    tx = ((room[1] if d0 > 0 else room[0]) - origin[0]) * i0
    ty = ((room[3] if d1 > 0 else room[2]) - origin[1]) * i1
    tz = ((room[5] if d2 > 0 else room[4]) - origin[2]) * i2
    if tx <= ty and tx <= tz:
        best, axis, sid = tx, 0, 1 if d0 > 0 else 0
    elif ty <= tz:
        best, axis, sid = ty, 1, 3 if d1 > 0 else 2
    else:
        best, axis, sid = tz, 2, 5 if d2 > 0 else 4
    for jb in range(n_cand):
        b = cand[jb]
        if rx < rects[b, 0] or rx > rects[b, 1] or ry < rects[b, 2] or ry > rects[b, 3]:
            continue
        a0 = rel[b, 0] * i0
        b0 = rel[b, 1] * i0
        a1 = rel[b, 2] * i1
        b1 = rel[b, 3] * i1
        a2 = rel[b, 4] * i2
        b2 = rel[b, 5] * i2
        lo0, hi0 = (a0, b0) if a0 < b0 else (b0, a0)
        lo1, hi1 = (a1, b1) if a1 < b1 else (b1, a1)
        lo2, hi2 = (a2, b2) if a2 < b2 else (b2, a2)
        tmax = min(hi0, min(hi1, hi2))
        if lo0 >= lo1 and lo0 >= lo2:
            tmin, amin = lo0, 0
        elif lo1 >= lo2:
            tmin, amin = lo1, 1
        else:
            tmin, amin = lo2, 2
        if tmin <= tmax and tmin > 1e-6 and tmin < best:
            best, axis, sid = tmin, amin, 6 + b
    hit_part = -1
    q0 = q1 = q2 = 0.0  # the ray in the hit part's frame
    for jq in range(n_cand_q):
        q = cand_q[jq]
        if (rx < part_rects[q, 0] or rx > part_rects[q, 1] or ry < part_rects[q, 2]
                or ry > part_rects[q, 3]):
            continue
        e0 = part_rot[q, 0, 0] * d0 + part_rot[q, 1, 0] * d1 + part_rot[q, 2, 0] * d2
        e1 = part_rot[q, 0, 1] * d0 + part_rot[q, 1, 1] * d1 + part_rot[q, 2, 1] * d2
        e2 = part_rot[q, 0, 2] * d0 + part_rot[q, 1, 2] * d1 + part_rot[q, 2, 2] * d2
        tlo, thi, alo = -1e30, 1e30, 0
        for k in range(3):
            e = e0 if k == 0 else (e1 if k == 1 else e2)
            if abs(e) < 1e-12:
                e = 1e-12
            ta = (-part_half[q, k] - rel_part[q, k]) / e
            tb = (part_half[q, k] - rel_part[q, k]) / e
            if ta > tb:
                ta, tb = tb, ta
            if ta > tlo:
                tlo, alo = ta, k
            if tb < thi:
                thi = tb
        if tlo <= thi and tlo > 1e-6 and tlo < best:
            best, axis, sid, hit_part = tlo, alo, 6 + nb + q, q
            q0, q1, q2 = e0, e1, e2
    d = (d0, d1, d2)
    qd = (q0, q1, q2)
    if sid < 0:
        depth_out[i] = 0.0
        grey_out[i] = 0.0
        sid_out[i] = -1
        return
    depth_out[i] = best
    sid_out[i] = sid
    if not shade:
        grey_out[i] = 0.0
        return
    px = origin[0] + best * d0
    py = origin[1] + best * d1
    pz = origin[2] + best * d2
    dn = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if hit_part >= 0:
        # Texture in the part's own frame, so the cloth moves with the limb.
        l0_ = rel_part[hit_part, 0] + best * q0
        l1_ = rel_part[hit_part, 1] + best * q1
        l2_ = rel_part[hit_part, 2] + best * q2
        u, v = _face_uv(axis, l0_, l1_, l2_)
        cosi = abs(qd[axis]) / dn
    else:
        u, v = _face_uv(axis, px, py, pz)
        cosi = abs(d[axis]) / dn
    texel = surf_texel[sid]
    u = (u + surf_offset[sid, 0]) / texel
    v = (v + surf_offset[sid, 1]) / texel
    # Footprint of the pixel on the surface in texels picks the mip level (trilinear).
    foot = best * dn / focal / max(cosi, 0.15) / texel
    tex = textures[surf_tex[sid]]
    if foot <= 1.0:
        # A pixel no larger than a texel: the finest level alone (the next one's weight is
        # 0), which spares its four reads and the log at the cameras' native resolutions.
        alb = surf_albedo[sid] + _bilinear(tex, level_offset[0], 512, u, v)
    else:
        lv = np.log2(foot)
        l0 = int(np.floor(lv))
        if l0 >= n_levels - 1:
            l0 = n_levels - 2
            fl = 1.0
        else:
            fl = lv - l0
        s0 = 512 >> l0
        sc0 = 1.0 / (1 << l0)
        g0 = _bilinear(tex, level_offset[l0], s0, u * sc0, v * sc0)
        g1 = _bilinear(tex, level_offset[l0 + 1], s0 >> 1, u * sc0 * 0.5, v * sc0 * 0.5)
        alb = surf_albedo[sid] + (g0 * (1 - fl) + g1 * fl)
    if alb < 0.02:
        alb = 0.02
    # Light from the ceiling: faces looking up are lit best; lamps every 3 m along z.
    ny = 0.0
    if hit_part >= 0:
        # The face's outward normal in the world; ny, nx as for the room's faces.
        sgn = -1.0 if qd[axis] > 0 else 1.0
        ny = -sgn * part_rot[hit_part, 1, axis]
        nx = -sgn * part_rot[hit_part, 0, axis]
        face = 0.62 + 0.38 * ny if ny > 0 else 0.62 + 0.1 * ny
        face += 0.08 * nx if nx > 0 else 0.04 * nx
    else:
        if axis == 1:
            ny = 1.0 if d1 > 0 else -1.0
        face = 0.62 + 0.38 * ny if ny > 0 else 0.62 + 0.1 * ny
        if axis == 0:
            face += 0.08 if d0 > 0 else -0.04
    lamp = 0.6 + 0.4 * _bump(pz / 3.0) * _bump(px / 4.0)
    grey_out[i] = illumination * alb * face * lamp


def box_rects(scene: Scene, t_w_cam: np.ndarray) -> np.ndarray:
    """Per box, its bounding rectangle on the camera's normalized image plane (x/z, y/z).

    A box wholly in front of the camera projects inside the hull of its projected corners, so
    rays outside the rectangle skip the box; a box reaching behind the camera gets no bound.
    """
    b = scene.boxes
    if len(b) == 0:
        return np.zeros((0, 4))
    sel = np.array([[0, 2, 4], [0, 2, 5], [0, 3, 4], [0, 3, 5],
                    [1, 2, 4], [1, 2, 5], [1, 3, 4], [1, 3, 5]])
    return _corner_rects(b[:, sel], t_w_cam)


_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)


def part_rects(parts: tuple[np.ndarray, np.ndarray, np.ndarray], t_w_cam: np.ndarray
               ) -> np.ndarray:
    """:func:`box_rects` for oriented boxes ``parts`` = (R_w_part, centres, half sizes)."""
    rot, centre, half = parts
    if len(rot) == 0:
        return np.zeros((0, 4))
    local = _SIGNS[None, :, :] * half[:, None, :]  # (P, 8, 3)
    corners = centre[:, None, :] + np.einsum("pij,pkj->pki", rot, local)
    return _corner_rects(corners, t_w_cam)


def _corner_rects(corners: np.ndarray, t_w_cam: np.ndarray) -> np.ndarray:
    r, o = t_w_cam[:3, :3], t_w_cam[:3, 3]
    c = (corners - o) @ r  # camera frame: R^T (p - o), row-wise
    z = c[..., 2]
    front = (z > 1e-6).all(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        xn = c[..., 0] / z
        yn = c[..., 1] / z
    rects = np.empty((len(corners), 4))
    rects[:, 0] = np.where(front, xn.min(1), -np.inf)
    rects[:, 1] = np.where(front, xn.max(1), np.inf)
    rects[:, 2] = np.where(front, yn.min(1), -np.inf)
    rects[:, 3] = np.where(front, yn.max(1), np.inf)
    # Boxes wholly behind the camera can never be hit.
    behind = (z <= 0).all(axis=1)
    rects[behind] = (np.inf, -np.inf, np.inf, -np.inf)
    return rects


_NO_PARTS = (np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3)))


def render(scene: Scene, t_w_cam: np.ndarray, rays: np.ndarray, focal: float,
           shade: bool = True, parts: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray cast one view: z-depth (m), grey radiance (~[0, 1]) and surface id per ray.

    ``rays`` are (N, 3) camera-frame rays with z = 1 (CameraModel.rays() flattened), so the
    hit distance along a ray is the z-depth; ``focal`` (pixels) sets the mip level. With
    ``shade`` False only depth and surface ids are computed (grey is 0). ``parts`` are the
    oriented boxes of the moving people at this view's time (``mmid.synth.people.parts_at``);
    their surface ids follow the scene's, from ``scene.n_surfaces`` on.
    """
    parts = _NO_PARTS if parts is None else parts
    n = rays.shape[0]
    depth = np.empty(n, dtype=np.float64)
    grey = np.empty(n, dtype=np.float64)
    sid = np.empty(n, dtype=np.int32)
    origin = np.ascontiguousarray(t_w_cam[:3, 3], dtype=np.float64)
    rot = np.ascontiguousarray(t_w_cam[:3, :3], dtype=np.float64)
    _cast(origin, rot, rays, float(focal), scene.room, scene.boxes, box_rects(scene, t_w_cam),
          scene.surf_tex, scene.surf_texel, scene.surf_offset, scene.surf_albedo,
          scene.textures, scene.level_offset, scene.illumination, shade, parts[0], parts[1],
          parts[2], part_rects(parts, t_w_cam), depth, grey, sid)
    return depth, grey, sid


def shade_rgb(scene: Scene, grey: np.ndarray, sid: np.ndarray) -> np.ndarray:
    """RGB radiance: the grey radiance tinted by each surface's colour."""
    tint = scene.surf_tint.astype(np.float32)[np.maximum(sid, 0)]
    return grey.astype(np.float32)[..., None] * tint
