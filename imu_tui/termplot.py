"""Terminal plots (plotext) for the headless modes' ``--plot``.

Kept out of the numpy-only core (``imu_tui.calibration``): this module is
imported only when a plot is asked for.
"""

from __future__ import annotations

import math
import re
import sys

import numpy as np
import plotext as plt

from imu_tui.calibration.allan import AllanResult

AXES = "xyz"


def allan_plot(doc: dict, res: AllanResult) -> str:
    """Log-log plot of ``--allan``'s result with −½ and +½ reference slopes.

    ``doc`` is the Allan summary (interfaces.md "Allan summary"), ``res`` the
    deviations (tau_s (k,), adev (k, 3) m/s^2). Returns the plot as text; colour
    codes only when stdout is a terminal.
    """

    plt.clear_figure()
    if not sys.stdout.isatty():
        plt.theme("clear")  # no colour codes in a pipe or a file
    tau = res.tau_s
    for i, a in enumerate(AXES):
        plt.plot(tau.tolist(), res.adev[:, i].tolist(), label=f"adev {a}", marker="dot")
    lo, hi = float(res.adev.min()) / 2.0, float(res.adev.max()) * 1.2
    ax = doc["axes"]["x"]
    k = ax["random_walk"]
    if k is None:  # a +1/2 reference through the minimum, for the eye
        j = int(np.argmin(res.adev[:, 0]))
        k = res.adev[j, 0] / math.sqrt(tau[j] / 3.0)
    refs = (
        ("slope -1/2 (N, x)", ax["white_noise_density"] / np.sqrt(tau)),
        ("slope +1/2 (K, x)", k * np.sqrt(tau / 3.0)),
    )
    for label, line in refs:
        keep = (line >= lo) & (line <= hi)  # only where it meets the data's range
        if keep.sum() >= 2:
            plt.plot(tau[keep].tolist(), line[keep].tolist(), label=label, marker="-")
    plt.xscale("log")
    plt.yscale("log")
    plt.title("Allan deviation (m/s^2) vs tau (s)")
    plt.xlabel("tau s")
    plt.plotsize(100, 30)
    text = plt.build()
    return text if sys.stdout.isatty() else re.sub(r"\x1b\[[0-9;]*m", "", text)
