"""Progress of long steps when stderr is not a terminal: a line at least every interval, silence for short steps."""

from __future__ import annotations

import io
import re
import sys
import time

import cv2
import numpy as np
import pytest

from vpr_analytics.errors import VprError
from vpr_analytics.extractors.base import Extractor
from vpr_analytics.extractors.parallel import describe_files
from vpr_analytics.progress import INTERVAL_ENV, Progress, interval_from_env


class Recorder(io.StringIO):
    """A non-terminal stream that remembers when each line arrived."""

    def __init__(self, tty: bool = False):
        super().__init__()
        self.tty = tty
        self.times: list[float] = []

    def isatty(self) -> bool:
        return self.tty

    def write(self, text: str) -> int:
        if text.strip():
            self.times.append(time.monotonic())
        return super().write(text)


class SlowExtractor(Extractor):
    """A fake technique that takes 25 ms per image (threads: no process start-up in the test)."""

    name = "slow"
    pool = "thread"

    def describe_image(self, image: np.ndarray) -> np.ndarray:
        time.sleep(0.025)
        return np.asarray([image.mean()], dtype=np.float32)


def test_extraction_prints_a_line_every_interval_when_piped(tmp_path, monkeypatch):
    paths = []
    for i in range(48):
        paths.append(tmp_path / f"{i:03d}.png")
        cv2.imwrite(str(paths[-1]), np.full((8, 8), i, dtype=np.uint8))
    monkeypatch.setenv(INTERVAL_ENV, "0.1")
    err = Recorder()
    monkeypatch.setattr(sys, "stderr", err)
    start = time.monotonic()
    desc = describe_files(SlowExtractor(), paths, workers=1)
    took = time.monotonic() - start
    lines = err.getvalue().splitlines()
    assert desc.shape == (48, 1)
    # 3 chunks of 16 images at 25 ms each: 1.2 s, ticks every 0.1 s -> about 11 lines, then "done"
    ticks = [ln for ln in lines if re.fullmatch(r"slow: describing: \d+/48 img \(\d+ %\), \d+ s(, about \d+ s left)?", ln)]
    assert len(ticks) >= 3, lines
    assert lines[-1].startswith("slow: describing: done, 48 img in "), lines
    assert len(ticks) + 1 == len(lines)  # nothing else, and no tqdm bar (stderr is not a terminal)
    gaps = np.diff([start, *err.times])
    assert gaps.max() < max(1.0, took / 3), gaps  # never silent for long (the interval is 0.1 s)


def test_a_step_shorter_than_the_interval_prints_nothing():
    err = Recorder()
    with Progress(10, "quick", stream=err, interval=10.0) as bar:
        bar.update(10)
    assert err.getvalue() == ""


def test_a_step_without_counts_says_it_is_still_running():
    err = Recorder()
    with Progress(None, "cohog: matching 3 x 3", stream=err, interval=0.05):
        time.sleep(0.3)
    lines = err.getvalue().splitlines()
    assert any(re.fullmatch(r"cohog: matching 3 x 3: running, \d+ s so far", ln) for ln in lines), lines
    assert re.fullmatch(r"cohog: matching 3 x 3: done, in \d+\.\d s", lines[-1]), lines


def test_a_failed_step_ends_with_stopped():
    err = Recorder()
    with pytest.raises(RuntimeError), Progress(5, "boom", stream=err, interval=0.05) as bar:
        bar.update(2)
        time.sleep(0.2)
        raise RuntimeError("x")
    assert err.getvalue().splitlines()[-1].startswith("boom: stopped, 2 img in "), err.getvalue()


def test_a_terminal_gets_the_tqdm_bar_and_no_plain_lines():
    err = Recorder(tty=True)
    with Progress(4, "bar", stream=err, interval=0.01) as bar:
        time.sleep(0.1)
        bar.update(4)
        assert bar._thread is None and bar._bar is not None
    assert bar.lines == 0


def test_disabled_progress_is_silent():
    err = Recorder()
    with Progress(4, "off", stream=err, interval=0.01, enabled=False):
        time.sleep(0.05)
    assert err.getvalue() == ""


@pytest.mark.parametrize("value", ["0", "-1", "soon", "inf", "nan"])
def test_a_bad_interval_is_an_error_naming_the_variable(monkeypatch, value):
    monkeypatch.setenv(INTERVAL_ENV, value)
    with pytest.raises(VprError, match=INTERVAL_ENV):
        interval_from_env()


def test_the_default_interval_is_ten_seconds(monkeypatch):
    monkeypatch.delenv(INTERVAL_ENV, raising=False)
    assert interval_from_env() == 10.0


class SlowMatching(SlowExtractor):
    """The slow fake with a matching step that takes 0.3 s."""

    def similarity(self, q_desc: np.ndarray, r_desc: np.ndarray) -> np.ndarray:
        time.sleep(0.3)
        return super().similarity(q_desc, r_desc)


def ingest_slow(tmp_path, monkeypatch, *extra: str):
    from click.testing import CliRunner

    import vpr_analytics.extractors as extractors
    from tests.test_ingest_images import make_gardens
    from vpr_analytics.cli.main import cli

    monkeypatch.setattr(extractors, "available", lambda: {**extractors.BUILTIN, "slow": f"{__name__}:SlowMatching"})
    monkeypatch.setenv(INTERVAL_ENV, "0.02")
    data = make_gardens(tmp_path / "raw")
    result = CliRunner().invoke(cli, ["--lake", str(tmp_path / "lake"), "ingest", "images", "--dataset", "gardens",
                                      "--data-dir", str(data), "--techniques", "slow", *extra])
    assert result.exit_code == 0, result.output
    return result.stderr


def test_image_ingest_reports_extraction_and_matching_when_piped(tmp_path, monkeypatch):
    err = ingest_slow(tmp_path, monkeypatch)
    # 6 query and 6 ref images at 25 ms each, then 0.3 s of matching, with a line every 0.02 s
    assert re.search(r"^slow query: describing: \d/6 img", err, re.M), err
    assert "slow query: describing: done, 6 img in" in err
    assert "slow ref: describing: done, 6 img in" in err
    assert re.search(r"^slow: matching 6 x 6: running, \d+ s so far$", err, re.M), err
    assert "slow: matching 6 x 6: done, in" in err


def test_quiet_image_ingest_prints_no_progress(tmp_path, monkeypatch):
    err = ingest_slow(tmp_path, monkeypatch, "--quiet")
    assert "describing" not in err and "matching" not in err and "writing scores" not in err, err
