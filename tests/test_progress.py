"""Progress and phase timing of a stage's long loops, as its log reports them."""

from __future__ import annotations

import logging
import re
import time

import pytest

from mmid.progress import Phases


def test_phases_charge_each_stretch_to_its_name_and_report_per_item(caplog):
    ph = Phases()
    for _ in range(4):
        ph.start()
        time.sleep(0.01)
        ph.mark("read")
        ph.mark("nothing")
        time.sleep(0.002)
        ph.mark("read")  # a phase marked twice in one item sums
    ms = ph.summary(4)
    assert list(ms) == ["read", "nothing"]  # the order they first appeared in
    assert ms["read"] >= 12.0  # both sleeps, whatever the box's load added
    assert ms["nothing"] < ms["read"] / 4
    with caplog.at_level(logging.INFO, logger="mmid.progress"):
        ph.log("reproject r", 4, "frame")
    assert "reproject r: 4 frames, per frame: read " in caplog.text
    assert "ms in all" in caplog.text


def test_time_before_start_is_charged_to_no_phase():
    ph = Phases()
    time.sleep(0.02)
    ph.start()
    ph.mark("work")
    assert ph.summary(1)["work"] < 10.0


def test_phase_totals_say_what_of_the_wall_no_phase_took(caplog):
    ph = Phases()
    ph.start()
    time.sleep(0.01)
    ph.mark("evk4")
    with caplog.at_level(logging.INFO, logger="mmid.progress"):
        ph.log_totals("ingest r.bag", 0.05)
    line = caplog.records[-1].getMessage()
    m = re.fullmatch(r"ingest r\.bag: 0\.05 s, of which evk4 ([0-9.]+) s; the rest ([0-9.]+) s",
                     line)
    assert m, line
    assert float(m[1]) + float(m[2]) == pytest.approx(0.05, abs=0.011)
