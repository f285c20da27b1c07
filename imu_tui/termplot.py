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
from imu_tui.errors import DataError

AXES = "xyz"


def allan_plot(doc: dict, res: AllanResult, key: str = "axes", unit: str = "m/s^2") -> str:
    """Log-log plot of ``--allan``'s result with −½ and +½ reference slopes.

    ``doc`` is the Allan summary (interfaces.md "Allan summary"), ``res`` the
    deviations (tau_s (k,), adev (k, 3) in ``unit``) of the summary's block ``key``
    (``axes``, or ``gyro_axes`` with ``unit`` rad/s for a gyro-only capture).
    Returns the plot as text; colour codes only when stdout is a terminal.
    """

    plt.clear_figure()
    if not sys.stdout.isatty():
        plt.theme("clear")  # no colour codes in a pipe or a file
    tau = res.tau_s
    shown = np.isfinite(res.adev) & (res.adev > 0)  # a log scale has no place for 0 or inf
    if not shown.any():
        raise DataError("--plot: no positive, finite Allan deviation to plot")
    for i, a in enumerate(AXES):
        keep = shown[:, i]
        plt.plot(tau[keep].tolist(), res.adev[keep, i].tolist(), label=f"adev {a}", marker="dot")
    lo, hi = float(res.adev[shown].min()) / 2.0, float(res.adev[shown].max()) * 1.2
    name = "x" if "x" in doc[key] else next(iter(doc[key]))  # (gyro: a constant axis is left out)
    ax, i = doc[key][name], AXES.index(name)
    k = ax["random_walk"]
    if k is None:  # a +1/2 reference through the minimum, for the eye
        j = int(np.argmin(np.where(shown[:, i], res.adev[:, i], np.inf)))
        k = res.adev[j, i] / math.sqrt(tau[j] / 3.0)
    refs = (
        (f"slope -1/2 (N, {name})", ax["white_noise_density"] / np.sqrt(tau)),
        (f"slope +1/2 (K, {name})", k * np.sqrt(tau / 3.0)),
    )
    for label, line in refs:
        keep = (line >= lo) & (line <= hi)  # only where it meets the data's range
        if keep.sum() >= 2:
            plt.plot(tau[keep].tolist(), line[keep].tolist(), label=label, marker="-")
    plt.xscale("log")
    plt.yscale("log")
    plt.title(f"Allan deviation ({unit}) vs tau (s)")
    plt.xlabel("tau s")
    plt.plotsize(100, 30)
    text = plt.build()
    return text if sys.stdout.isatty() else re.sub(r"\x1b\[[0-9;]*m", "", text)
