"""Pairing in time: the synchronized frame pairs of a recording for one event camera, an RGB
frame (with its depth) beside a DAVIS APS frame or an EVK4 event image, spread over time."""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path

import numpy as np

from mmid.calibrate.images import event_image
from mmid.calibrate.inputs import (
    camera_size,
    depth_scale,
    event_counts,
    frame_times,
    gyro_at,
    read_event_window,
)
from mmid.calibrate.pairs import Pair
from mmid.errors import CalibrationInputError
from mmid.formats.clock_mapping import REFERENCE, ClockMap, load_sync
from mmid.formats.frame_rows import check_frame_indices, open_frames
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.sample_times import DEPTH_FRAME, RGB_FRAME, nearest_frames, sample_times


def pick_per_span(cost: np.ndarray, ok: np.ndarray, n_spans: int) -> list[int]:
    """Cut the candidates into ``n_spans`` spans in time order and take from each the usable
    (``ok``) one of least ``cost``, the first of equal costs; a span with none gives none."""
    chosen = []
    for span in np.array_split(np.arange(cost.size), max(1, n_spans)):
        span = span[ok[span]]
        if span.size:
            chosen.append(int(span[np.argmin(cost[span])]))
    return chosen


def pick_spread(cost: np.ndarray, ok: np.ndarray, n: int) -> list[int]:
    """Up to ``n`` usable candidates, spread over time: one per span (``pick_per_span``),
    then, where spans had none, the usable ones of least cost at least a quarter span from
    every one already taken, in time order.

    Why the fill: a dim recording's usable EVK4 windows bunch in its few quick turns, so most
    spans give none, and a fit on two pairs missed by 1.2 deg where the same recording's six
    filled pairs are within 0.15 (benchmarks/history/calibrate.md). The DAVIS's spans fill
    the same way where a span has no APS frame within ``max_frame_dt_us``.
    """
    chosen = pick_per_span(cost, ok, n)
    gap = max(1, cost.size // max(1, 4 * n))
    for c in np.argsort(np.where(ok, cost, np.inf), kind="stable"):
        if len(chosen) >= n or not ok[c]:
            break
        if all(abs(int(c) - k) >= gap for k in chosen):
            chosen.append(int(c))
    return sorted(chosen)


def select_pairs(ingest_dir: Path, sync_json: Path, cam: str, n_pairs: int,
                 options: dict, r_ref_imu: np.ndarray | None = None) -> list[Pair]:
    """Up to ``n_pairs`` frame pairs of one recording for camera ``cam``, spread over time.

    The recording is cut into ``n_pairs`` spans and each gives one sample (a span with none
    usable gives its place to a usable one elsewhere: ``pick_spread``): for the DAVIS the
    one with the shortest gap between the RGB and the APS frame (weighted by the gyro rate;
    the gyro compensates rotation over the gap, not translation), for the EVK4 the fastest
    rotation among windows with enough events (rotational flow then dominates, which the
    predicted event image models). ``r_ref_imu`` rotates D435i gyro readings into the
    reference frame.
    """
    layout = IngestLayout(ingest_dir)
    clocks = load_sync(sync_json)
    samples = sample_times(ingest_dir, clocks, [cam])
    have_rgb = np.flatnonzero(np.asarray(samples[RGB_FRAME]) >= 0)
    if have_rgb.size == 0:
        return []
    color_index, color_t = frame_times(layout, "d435i_color")
    color_ref = clocks.get(REFERENCE, ClockMap.identity()).to_ref(color_t)
    pos_of = {int(i): k for k, i in enumerate(color_index)}
    rgb_rows = np.asarray(samples[RGB_FRAME])[have_rgb]
    t_rgb = np.array([color_ref[pos_of[int(i)]] for i in rgb_rows], dtype=np.int64)
    gyro = gyro_at(layout, t_rgb)
    rate = np.ones(t_rgb.size) if gyro is None else np.linalg.norm(gyro, axis=1) + 1e-3
    r_ref_imu = np.eye(3) if r_ref_imu is None else np.asarray(r_ref_imu, dtype=np.float64)
    half = int(options["event_window_us"]) // 2
    if cam == "davis":
        d_index, d_t = frame_times(layout, "davis")
        d_ref = clocks[cam].to_ref(d_t)
        pos = nearest_frames(t_rgb, d_ref, float(options["max_frame_dt_us"]))
        ok = pos >= 0
        dt = np.where(ok, d_ref[np.maximum(pos, 0)] - t_rgb, 0)
        # the gyro compensates rotation over the gap, not translation: prefer short gaps,
        # then slow turns (the compensation's error grows with the rate)
        cost = np.abs(dt) * (1.0 + rate)
        extra = np.where(ok, d_index[np.maximum(pos, 0)], -1)
    else:
        t_cam = clocks[cam].to_sensor(t_rgb)
        counts = event_counts(layout, cam, t_cam - half, t_cam + half)
        ok = counts >= int(options["min_events"])
        extra = t_cam
        dt = np.zeros(t_rgb.size)
        # the fastest turn, whatever its axis: choosing pan and tilt in turn (so that both
        # edge directions show) helped estimate: pose but left the dim corridor's EVK4 edge
        # error at 1.0 px instead of 0.76 (benchmarks/history/calibrate.md)
        cost = -rate
    chosen = pick_spread(cost, ok, n_pairs)
    size = camera_size(layout, cam)
    scale = depth_scale(layout)
    out = []
    with ExitStack() as opened:
        depth = opened.enter_context(open_frames(layout, "d435i_depth"))
        rgb = opened.enter_context(open_frames(layout, "d435i_color"))
        aps = opened.enter_context(open_frames(layout, "davis")) if cam == "davis" else None
        check_frame_indices(depth, np.asarray(samples[DEPTH_FRAME])[have_rgb[chosen]],
                            "d435i_depth", CalibrationInputError)
        check_frame_indices(rgb, np.asarray(rgb_rows)[chosen], "d435i_color",
                            CalibrationInputError)
        if aps is not None:
            check_frame_indices(aps, np.asarray(extra)[chosen], "davis", CalibrationInputError)
        for c in chosen:
            s = int(have_rgb[c])
            where = f"{ingest_dir}: sample {s}"
            d = depth.row(int(samples[DEPTH_FRAME][s])).astype(np.float32) * scale
            col = rgb.row(int(rgb_rows[c]))
            if cam == "davis":
                obs = aps.row(int(extra[c])).astype(np.float32)
                kind = "grey"
            else:
                x, y = read_event_window(layout.events(cam), int(extra[c]) - half,
                                         int(extra[c]) + half)
                obs = event_image(x, y, *size)
                kind = "events"
            omega = None
            if gyro is not None:
                # the mean rate over the gap, for the motion compensation
                g = gyro_at(layout, np.array([t_rgb[c] + dt[c] / 2.0]))[0]
                omega = r_ref_imu @ g
            out.append(Pair(d, col, obs, kind, where, omega, float(dt[c])))
    return out

