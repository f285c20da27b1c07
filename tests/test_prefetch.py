"""Read-ahead (``io.prefetch``): the same items in order, errors after the items before
them, a prompt stop; and ``--batch`` reading ahead gives the numbers and messages of
the run that does not (with ``--out``)."""

import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from imu_tui.io.prefetch import Prefetch


def test_the_items_come_in_order_and_all():
    items = list(Prefetch(iter(range(1000)), depth=2))
    assert items == list(range(1000))


def test_an_error_comes_after_the_items_before_it():
    def gen():
        yield from range(5)
        raise ValueError("line 6: not a number")

    p = Prefetch(gen(), depth=2)
    got = []
    with pytest.raises(ValueError, match="line 6: not a number"):
        for x in p:
            got.append(x)
    assert got == [0, 1, 2, 3, 4]
    assert list(p) == []  # exhausted, no second error


def test_close_stops_a_reader_that_waits_on_a_full_queue():
    made = []

    def endless():
        i = 0
        while True:
            made.append(i)
            yield i
            i += 1

    p = Prefetch(endless(), depth=2)
    assert next(p) == 0
    time.sleep(0.2)  # the thread fills the queue and waits
    assert len(made) <= 5  # bounded: it does not run away
    t0 = time.monotonic()
    p.close()
    assert time.monotonic() - t0 < 2.0
    assert not any(t.name == "imu-tui-read" and t.is_alive() for t in threading.enumerate())


def _long_file(path, n, bad_row=None):
    t = np.arange(n) * 0.01
    rng = np.random.default_rng(4)
    a = rng.normal([0.1, -0.2, 9.8], 0.05, (n, 3))
    lines = ["t_s,ax_mps2,ay_mps2,az_mps2"] + [
        f"{ti:.2f},{x:.5f},{y:.5f},{z:.5f}" for ti, (x, y, z) in zip(t, a, strict=True)
    ]
    if bad_row is not None:
        lines[bad_row] = f"{t[bad_row - 1]:.2f},0.1,oops,9.8"
    path.write_text("\n".join(lines) + "\n")


def test_batch_reading_ahead_gives_the_same_summary_and_the_same_error(tmp_path):
    """200 000 rows run compiled: without --out the reader runs ahead on a thread, with
    --out it does not; the summaries are equal, and a bad row deep in the file is the
    same one-line `file:line: what` either way."""
    path = tmp_path / "long.csv"
    _long_file(path, 200_000)
    cmd = [sys.executable, "-m", "imu_tui", "--batch", str(path), "--json"]
    ahead = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    plain = subprocess.run([*cmd, "--out", str(tmp_path / "est.csv")], capture_output=True,
                           text=True, timeout=300)  # fmt: skip
    assert ahead.returncode == 0 and plain.returncode == 0, (ahead.stderr, plain.stderr)
    a, b = json.loads(ahead.stdout), json.loads(plain.stdout)
    assert a["samples"] == 200_000 and a["results"] == b["results"]
    bad = tmp_path / "bad.csv"
    _long_file(bad, 200_000, bad_row=190_001)
    errs = []
    for extra in ([], ["--out", str(tmp_path / "est2.csv")]):
        proc = subprocess.run([sys.executable, "-m", "imu_tui", "--batch", str(bad), *extra],
                              capture_output=True, text=True, timeout=300)  # fmt: skip
        assert proc.returncode == 1, proc.stderr
        errs.append(proc.stderr.strip().splitlines())
    assert errs[0] == errs[1] and len(errs[0]) == 1 and "bad.csv:190002:" in errs[0][0]
