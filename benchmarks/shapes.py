"""Recordings shaped like real ones, for the benchmarks: 7 columns, host-clock Δt.

``write_recording(path, rows)`` writes ``t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,
gy_radps,gz_radps`` at a nominal 100 Hz whose stamps carry a host clock's jitter
(what ``--record`` writes: the time a line arrived, microseconds, so nearly every
Δt is distinct): t_k = k / 100 + |N(0, 0.3 ms)| kept increasing. The board lies
flat with slow strokes on x and y, noise of a MEMS part; seeded, written chunk by
chunk (bounded memory).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HEADER = "t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps"
G0 = 9.80665
RATE_HZ = 100.0
JITTER_S = 0.3e-3


def host_clock_times(start: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """Stamps k / RATE_HZ + |jitter| (s), k = start … start + n − 1; increasing
    since the jitter stays below half a period."""
    k = np.arange(start, start + n)
    return k / RATE_HZ + np.abs(rng.normal(0.0, JITTER_S, n))


def write_recording(path: Path, rows: int, seed: int = 0, chunk: int = 200_000) -> None:
    """Write ``rows`` rows of the 7-column recording to ``path``."""
    rng = np.random.default_rng(seed)
    fmt = "%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f\n"
    with open(path, "w") as fh:
        fh.write(HEADER + "\n")
        for start in range(0, rows, chunk):
            n = min(chunk, rows - start)
            t = host_clock_times(start, n, rng)
            a = rng.normal(0, 0.05, (n, 3))
            a[:, 0] += 0.8 * np.sin(2 * np.pi * 0.2 * t)
            a[:, 1] += 0.5 * np.sin(2 * np.pi * 0.13 * t)
            a[:, 2] += G0
            g = rng.normal(0, 0.01, (n, 3))
            table = np.column_stack([t, a, g])
            fh.write((fmt * n) % tuple(table.ravel().tolist()))
