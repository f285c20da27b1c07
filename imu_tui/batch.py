"""``imu-tui --batch FILE``: filter a recording headless, print a summary, write estimates.

Streaming: reader chunks -> ``Pipeline.process`` -> estimates writer and running
metrics, so memory does not depend on the file's length. ``--out`` goes through
``imu_tui.io.outfile``: checked before the work (never an input, a device, a
folder or a FIFO), streamed into a hidden temporary in the same folder and renamed
only when the whole file went through, so an interrupted or failed run never
leaves a partial or complete-looking file.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import stat
import sys
from pathlib import Path
from typing import Any

import numpy as np

from imu_tui.errors import DataError, UsageError
from imu_tui.io.prefetch import Prefetch
from imu_tui.pipeline import AXES, EstimateChunk, Pipeline, PipelineConfig
from imu_tui.report import Metrics, PlotData, build_summary, print_summary


def estimate_columns(
    axes: tuple[str, ...], labels: tuple[str, ...], model: str
) -> list[tuple[str, str]]:
    """``(column name, printf format)`` of the estimates CSV (interfaces.md "Estimates").

    ``t_s``; then per axis ``a``: ``v_meas_<a>_mps`` and per filter ``f``:
    ``v_<f>_<a>_mps``, ``lambda_<f>_<a>``, ``gain_<f>_<a>``, ``nis_<f>_<a>``
    (``--model zupt`` adds ``bias_<f>_<a>_mps2``). With ``--model joint`` λ and NIS
    are one per filter: ``lambda_<f>``, ``nis_<f>`` follow the per-axis columns.
    ``--model zupt`` ends with ``still`` (0/1). ``--model ins`` (nav-frame axes x, y,
    z; ``v_meas`` is the strapdown integration without updates) adds per axis
    ``p_<f>_<a>_m``, ``bias_<f>_<a>_mps2``, ``gbias_<f>_<a>_radps``, one λ and NIS per
    filter as joint, then ``roll_<f>_rad``, ``pitch_<f>_rad``, ``yaw_<f>_rad`` and ``still``.
    """
    cols = [("t_s", "%.15g")]  # 15 digits: epoch seconds keep microseconds
    one_lambda = model in ("joint", "ins")  # one λ and NIS per filter, not per axis
    for a in axes:
        cols.append((f"v_meas_{a}_mps", "%.10g"))
        for f in labels:
            cols.append((f"v_{f}_{a}_mps", "%.10g"))
            if model == "ins":
                cols.append((f"p_{f}_{a}_m", "%.10g"))
            if not one_lambda:
                cols.append((f"lambda_{f}_{a}", "%.10g"))
            cols.append((f"gain_{f}_{a}", "%.10g"))
            if not one_lambda:
                cols.append((f"nis_{f}_{a}", "%.10g"))
            if model in ("zupt", "ins"):
                cols.append((f"bias_{f}_{a}_mps2", "%.10g"))
            if model == "ins":
                cols.append((f"gbias_{f}_{a}_radps", "%.10g"))
    if one_lambda:
        for f in labels:
            cols += [(f"lambda_{f}", "%.10g"), (f"nis_{f}", "%.10g")]
    if model == "ins":
        for f in labels:
            cols += [(f"{angle}_{f}_rad", "%.10g") for angle in ("roll", "pitch", "yaw")]
    if model in ("zupt", "ins"):
        cols.append(("still", "%d"))
    return cols


def estimate_table(
    est: EstimateChunk, axes: tuple[str, ...], labels: tuple[str, ...], model: str
) -> np.ndarray:
    """(n, columns) float array in the order of ``estimate_columns``."""
    return np.column_stack(estimate_series(est, axes, labels, model))


def estimate_series(
    est: EstimateChunk, axes: tuple[str, ...], labels: tuple[str, ...], model: str
) -> list[np.ndarray]:
    """The columns of ``estimate_table``, each (n,), in the order of ``estimate_columns``."""
    cols: list[np.ndarray] = [est.t_s]
    one_lambda = model in ("joint", "ins")
    for i, _ in enumerate(axes):
        cols.append(est.v_meas[:, i])
        for f in labels:
            out = est.filters[f]
            cols.append(out.x[:, i])
            if model == "ins":
                cols.append(out.p[:, i])
            if not one_lambda:
                cols.append(out.lam[:, i])
            cols.append(out.gain[:, i])
            if not one_lambda:
                cols.append(out.nis[:, i])
            if model in ("zupt", "ins"):
                cols.append(out.bias[:, i])
            if model == "ins":
                cols.append(out.gyro_bias[:, i])
    if one_lambda:
        for f in labels:
            cols += [est.filters[f].lam[:, 0], est.filters[f].nis[:, 0]]
    if model == "ins":
        for f in labels:
            cols += [est.filters[f].rpy[:, j] for j in range(3)]
    if model in ("zupt", "ins"):
        assert est.still is not None
        cols.append(est.still.astype(float))
    return cols


class EstimatesWriter:
    """Streams the estimates CSV into an :class:`~imu_tui.io.outfile.OutputFile`
    (a hidden temporary beside ``path``), renamed over ``path`` on ``commit``.

    The rows are formatted and written by one worker thread, in order, while the
    caller goes on reading and filtering (the compiled formatter releases the GIL,
    so the two share the machine's cores); at most ``PENDING`` chunks wait, which
    bounds memory. When the worker is behind (``PENDING`` chunks wait already), the
    caller formats its chunk itself instead of waiting idle, and the worker writes
    the text in turn. A failure in the worker is raised by the next ``write`` or by
    ``commit``."""

    BLOCK_ROWS = 4096  # per call of the formatting loop (a 3 MB buffer at 27 columns)
    PENDING = 2

    def __init__(
        self,
        path: str,
        axes: tuple[str, ...],
        labels: tuple[str, ...],
        model: str,
        inputs: tuple[str, ...] = (),
    ):
        from collections import deque
        from concurrent.futures import ThreadPoolExecutor

        from imu_tui.io.outfile import OutputFile
        from imu_tui.numfmt import ColumnFormatter

        self.path = Path(path)
        self.axes, self.labels, self.model = axes, labels, model
        cols = estimate_columns(axes, labels, model)
        # "%.12g" -> 12, "%d" -> 0: the precisions numfmt takes
        precisions = [0 if fmt == "%d" else int(fmt[2:-1]) for _, fmt in cols]
        self._formatter = ColumnFormatter(precisions, block_rows=self.BLOCK_ROWS)
        self._own = ColumnFormatter(precisions, block_rows=self.BLOCK_ROWS)  # the caller's
        self.formatted_here = 0  # chunks the caller formatted (the worker was behind)
        self._out = OutputFile(path, inputs)
        self._out.write((",".join(name for name, _ in cols) + "\n").encode("ascii"))
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="imu-tui-out")
        self._pending: deque = deque()

    def write(self, est: EstimateChunk) -> None:
        """Append one chunk of estimates (``numfmt``: printf's digits, fast)."""
        n = len(est)
        if n == 0:
            return
        # (columns, n): one contiguous row per column, copied here (the worker must not
        # read arrays the caller may reuse) in one pass per column that also turns
        # -0.0 into 0.0 (x + 0.0), so the file never says "-0"
        series = estimate_series(est, self.axes, self.labels, self.model)
        table = np.empty((len(series), n))
        for row, column in zip(table, series, strict=True):
            np.add(column, 0.0, out=row)
        while self._pending and self._pending[0].done():
            self._pending.popleft().result()
        if len(self._pending) >= self.PENDING:
            # the worker is behind: format here (both cores format) rather than wait
            pieces: list[bytes] = []
            self._own.write(table, lambda piece: pieces.append(bytes(piece)))
            self.formatted_here += 1
            task, arg = self._write_pieces, pieces
        else:
            task, arg = self._write_table, table
        while len(self._pending) >= self.PENDING:
            self._pending.popleft().result()
        self._pending.append(self._pool.submit(task, arg))

    def _write_table(self, table: np.ndarray) -> None:
        # the compiled formatter releases the GIL; each piece goes straight to the
        # file (the buffer is reused, nothing copied)
        self._formatter.write(table, self._out.write)
        self._start_writeback()

    def _write_pieces(self, pieces: list[bytes]) -> None:
        for piece in pieces:
            self._out.write(piece)
        self._start_writeback()

    def _start_writeback(self) -> None:
        """Hand what the file has so far to the disk now, without waiting (Linux's
        POSIX_FADV_DONTNEED starts the writeback of dirty pages, then drops the clean
        ones from the page cache): commit's fsync then waits for the last chunk only,
        not the whole file, and a long file does not crowd out the page cache (whose
        reused pages are also cheaper to write into than fresh ones: 0.07 s instead
        of 0.3 s of system time for the 286 MB of 1M rows, measured). Advice only: bytes still
        in the file object's buffer go at the next write or at commit."""
        file = self._out.file
        if file is None or not hasattr(os, "posix_fadvise"):
            return
        try:
            os.posix_fadvise(file.fileno(), 0, 0, os.POSIX_FADV_DONTNEED)
        except OSError:
            pass

    def _drain(self) -> None:
        try:
            while self._pending:
                self._pending.popleft().result()
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)

    def commit(self) -> None:
        """Wait for the worker, flush, fsync and rename to the final name."""
        self._drain()
        self._out.commit()

    def abort(self) -> None:
        """Stop the worker and delete the temporary file (the final name is left as it
        was)."""
        try:
            self._drain()
        except Exception:  # noqa: BLE001  # the run failed already; the file goes
            pass
        finally:
            self._out.abort()


class _Progress:
    """A progress bar on stderr (rows done out of an estimate from the file size)."""

    def __init__(self, path: str) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

        self._progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn("{task.completed:,.0f} rows"),
            TimeRemainingColumn(),
            console=Console(file=sys.stderr),
            transient=True,
        )
        self._task = self._progress.add_task(Path(path).name, total=_estimate_rows(path))
        self._progress.start()

    def advance(self, rows: int) -> None:
        self._progress.advance(self._task, rows)

    def describe(self, text: str) -> None:
        """The text left of the bar (the file's name; "compiling filters…")."""
        self._progress.update(self._task, description=text)

    def close(self) -> None:
        self._progress.stop()


def _estimate_rows(path: str) -> float | None:
    """Rows in a plain-text file, estimated from its size and its first 64 KiB (None
    for anything but a regular file: reading a pipe, FIFO or stdin here would take
    the bytes the spool must see)."""
    if path.endswith(".gz"):
        return None
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            return None
        size = st.st_size
        with open(path, "rb") as fh:
            head = fh.read(65536)
    except OSError:
        return None
    lines = head.count(b"\n")
    return size / (len(head) / lines) if lines else None


def _finite(value: Any) -> Any:
    """JSON has no NaN/inf: map them to null, recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def _inputs(args: argparse.Namespace) -> tuple[str, ...]:
    """Every file ``--batch`` reads: the recording, its sidecar, --calibration, --noise-from."""
    from imu_tui.io.recording import sidecar_path

    files = (args.batch, str(sidecar_path(args.batch)), args.calibration, args.noise_from)
    return tuple(f for f in files if f)


def run(args: argparse.Namespace) -> int:
    """The ``--batch`` mode; returns the exit code (errors are raised for cli.py).

    One file: its summary (a table, or ``--json``), ``--out``, ``--plot``. Several
    files or a folder: ``imu_tui.multibatch`` (one summary row per file).
    """
    files = list(args.batch) if isinstance(args.batch, list | tuple) else [args.batch]
    if len(files) == 1 and not Path(files[0]).is_dir():
        one = argparse.Namespace(**{**vars(args), "batch": files[0]})
        summary, notes, plot = run_file(one)
        if args.json:
            print(json.dumps(summary, indent=2))
        else:
            print_summary(summary, notes=notes)
        if plot is not None:
            stream = sys.stderr if args.json else sys.stdout
            stream.write(plot.render(color=stream.isatty()))
        return 0
    from imu_tui.multibatch import run_many

    return run_many(args, files)


def table_options(args: argparse.Namespace) -> dict[str, Any]:
    """The reader options of the command line (``--rate``, ``--sensor``,
    ``--columns``, ``--units``, ``--time-unit``) as ``open_table`` keywords."""
    return {
        "rate_hz": getattr(args, "rate", None),
        "sensor": getattr(args, "sensor", None),
        "columns": getattr(args, "columns", None),
        "units": getattr(args, "units", None),
        "time_unit": getattr(args, "time_unit", None),
    }


#: ``--batch`` runs the per-sample loops uncompiled for a file of up to this many
#: samples (estimated from its size; by ``--model``): numba's fixed start-up (import,
#: then loading the cached code: 0.8–2 s on the 2-core development machine) costs
#: more there than the uncompiled loops: ``velocity`` 5–10 µs a row (3 filters × 2
#: axes and the gyro's turn check, a numpy prefix product; both paths take about as
#: long near 300 000 rows), ``joint`` 15–25 µs a row (break-even about 90 000),
#: ``zupt`` about 160 µs a row (``benchmarks/cold_start.py``). The thresholds sit
#: well below those break-even points, so the plain path is never the slower one.
#: The numbers are the same either way (tests/test_estimation_kernels.py,
#: tests/test_batch_paths.py).
PLAIN_ROWS = {"velocity": 150_000, "joint": 50_000, "zupt": 5_000}


def _numba_loaded() -> bool:
    return "numba" in sys.modules


def compile_for(path: str, model: str) -> bool:
    """Whether to run compiled loops for filtering ``path``: not when numba is not
    loaded yet and the file holds at most ``PLAIN_ROWS[model]`` samples."""
    if _numba_loaded():  # already paid for (several files in one process)
        return True
    rows = _estimate_rows(path)
    return rows is None or rows > PLAIN_ROWS.get(model, 0)


def run_file(args: argparse.Namespace) -> tuple[dict[str, Any], list[str], PlotData | None]:
    """Filter the one recording ``args.batch``: (the summary, its note lines, the plot
    data or None). Writes ``--out``; errors are raised (DataError, UsageError).
    Short files run the loops uncompiled (``compile_for``)."""
    from imu_tui import jit

    config = PipelineConfig.from_args(args)
    before = jit.use_compiled(compile_for(args.batch, config.model.name))
    try:
        return _run_file(args, config)
    finally:
        jit.use_compiled(before)


def _run_file(
    args: argparse.Namespace, config: PipelineConfig
) -> tuple[dict[str, Any], list[str], PlotData | None]:
    if args.out:  # a refused --out fails before any work
        from imu_tui.io.outfile import check_target

        check_target(args.out, _inputs(args), bool(getattr(args, "force", False)))
    smoother = _smoother(args, config)  # --smooth (zupt): hold, smooth, then consume
    from imu_tui.io.spool import open_input
    from imu_tui.io.table import open_table

    source = open_input(args.batch)  # a pipe, FIFO or stdin (-): spooled, bounded wait
    path = source.name
    reader = open_table(source.path, name=source.name, **table_options(args))
    chunks = iter(reader)
    # the first chunk before the filters are built: a bad file fails without
    # paying for the compiled kernels' start-up
    first = next(chunks, None)
    pipe = Pipeline(config, record=smoother.record if smoother is not None else False)
    metrics = Metrics(config.axes, config.labels)
    plot = PlotData(config.axes, config.labels) if args.plot else None
    show_progress = not args.quiet and sys.stderr.isatty()
    writer = (
        EstimatesWriter(args.out, config.axes, config.labels, config.model.name, _inputs(args))
        if args.out
        else None
    )
    from imu_tui.jit import numba_available

    if writer is None and numba_available():
        # compiled reader and filters (nogil): the next blocks are parsed on the other
        # core meanwhile (with --out the writer's thread has that core already)
        chunks = Prefetch(chunks)
    progress = _Progress(path) if show_progress else None
    if progress is not None:
        from imu_tui.jit import cold

        if cold():  # numba compiles on the first chunk (a first run: seconds)
            progress.describe("compiling filters…")

    def consume(est: EstimateChunk) -> None:
        metrics.update(est)
        if writer is not None:
            writer.write(est)
        if plot is not None:
            plot.update(est)

    def take(est: EstimateChunk) -> None:
        if smoother is None:
            consume(est)
            return
        try:
            smoother.add(est)
        except ValueError as exc:
            raise DataError.at(path, None, str(exc)) from None

    try:
        for chunk in itertools.chain([first] if first is not None else [], chunks):
            take(_named(path, pipe.process, chunk))
            if progress is not None:
                progress.describe(Path(path).name)
                progress.advance(len(chunk.t_s))
        take(_named(path, pipe.flush))
        if smoother is not None:
            for est in smoother.release():
                consume(est)
        if metrics.samples == 0:
            raise DataError.at(path, None, "no samples")
        if writer is not None:
            writer.commit()
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    finally:
        if isinstance(chunks, Prefetch):
            chunks.close()
        if progress is not None:
            progress.close()

    warnings = _warnings(args, reader, pipe, metrics, config)
    detector = getattr(pipe, "detector", None) or getattr(pipe, "navigator", None)
    summary = _finite(build_summary(path, metrics, config.model, warnings, detector))
    honest = (getattr(reader.time_rules, "stats", None) or {}).get("rate_hz")
    if honest is not None:  # gaps: their time is no sample interval (see io.timeline)
        summary["rate_hz"] = honest
    notes = _notes(pipe, config)
    mapping = getattr(reader, "mapping_note", "")
    if mapping:
        notes.insert(0, f"columns: {mapping}")
    return summary, notes, plot


def _named(path: str, func: Any, *args: Any) -> EstimateChunk:
    """Call a pipeline step; a DataError from it gets the file's name in front."""
    try:
        return func(*args)
    except DataError as exc:
        raise DataError.at(path, None, str(exc)) from None


def _smoother(args: argparse.Namespace, config: PipelineConfig) -> Any:
    """The ``--smooth [rts|linear]`` collector (zupt: rts; ins: rts or linear), or None."""
    method = getattr(args, "smooth", None)
    if not method:
        return None
    method = "rts" if method is True else method
    if config.model.name == "ins":
        from imu_tui.estimation.ins_smoother import InsSmoothedRun

        return InsSmoothedRun(config.labels, method)
    if config.model.name != "zupt":
        raise UsageError("--smooth needs --model zupt or --model ins")
    if method != "rts":
        raise UsageError(f"--smooth {method} is for --model ins (zupt smooths with rts)")
    from imu_tui.estimation.smoother import SmoothedRun

    return SmoothedRun(config.model, config.labels)


def _notes(pipe: Pipeline, config: PipelineConfig) -> list[str]:
    nav = getattr(pipe, "navigator", None)
    if nav is not None:
        k0 = nav.bank.aligned_at
        return [
            *config.notes,
            f"ins: nav frame level, z up, x the board's initial heading; aligned on the "
            f"rest ending at sample {k0}; stance {config.stance}: {nav.stances} still "
            f"periods, {100 * nav.still_fraction:.1f} % of the samples",
        ]
    notes = _zupt_notes(pipe, config)
    if pipe.vertical is None:
        return ["gravity: not removed (no axis read ±g over the first second)", *notes]
    axis, sign = pipe.vertical
    where = AXES[axis]
    used = "filtered" if where in config.axes else "not filtered"
    return [
        f"gravity: {sign * config.gravity_mps2:+g} m/s^2 removed from {where} "
        f"(vertical axis, {used})",
        *notes,
    ]


def _zupt_notes(pipe: Pipeline, config: PipelineConfig) -> list[str]:
    det = getattr(pipe, "detector", None)
    if det is None:
        return [*config.notes]  # (velocity, joint: a --gravity note at most)
    return [
        *config.notes,
        f"zupt: {100 * det.fraction:.1f} % of the samples still ({det.periods} still periods)",
    ]


def _warnings(
    args: argparse.Namespace,
    reader: Any,
    pipe: Pipeline,
    metrics: Metrics,
    config: PipelineConfig,
) -> list[str]:
    out = [str(w) for w in getattr(reader, "warnings", [])]
    out += pipe.warnings
    skipped = int(getattr(pipe.bank, "skipped", 0) or 0) if pipe.bank is not None else 0
    if skipped:
        out.append(
            f"{skipped} samples missing an axis: the filters only predicted there "
            "(the measured velocity holds)"
        )
    meta = getattr(reader, "meta", {}) or {}
    if args.calibration and meta.get("calibration"):
        out.append(
            "the recording's sidecar says a calibration was applied when it was recorded; "
            "--calibration applies another on top"
        )
    t0 = metrics.t_first or 0.0
    for label, t in metrics.diverged.items():
        out.append(
            f"{label} diverged: its estimates are not finite from t = {t - t0:.3f} s "
            "(an unstable model, e.g. --model-error phi > 1 over a long file)"
        )
    caps = {f.label: f.lambda_max for f in config.filters}
    for axis, per_filter in metrics.results().items():
        for label, r in per_filter.items():
            top = r["lambda_max"]
            if top is not None and label in caps and top >= caps[label]:
                out.append(f"λ of {label} on {axis} reached --lambda-max {caps[label]:g}")
    return out
