"""Opening a recording, another tool's CSV or a raw serial log: ``open_table``.

``open_table(path, rate_hz=None, sensor=None)`` looks at the file's first lines
(``imu_tui.io.sniff``) and returns the reader that fits: a
:class:`~imu_tui.io.csvreader.TableReader` for a CSV with a header row, a
:class:`~imu_tui.io.rawlog.RawLogReader` for device lines. Either way iterating
it yields :class:`~imu_tui.io.chunk.TableChunk` blocks of about ``chunk_rows``
rows in SI units (memory bounded however long the file), and bad input raises
``DataError`` ``file:line: what``. Where things are:

- ``textstream``: opening a path (plain or gzip), bounded lines and blocks;
- ``sniff``: raw serial log or CSV table?
- ``columns``: the header -> column mapping and units;
- ``csvreader`` (with ``csvblocks``, the block parser): CSV tables;
- ``rawlog``: raw serial logs, through the framer and line parsers;
- ``chunk``: the :class:`TableChunk` value; ``sidecar``: ``FILE.meta.json``.
"""

from __future__ import annotations

import os

from imu_tui.io.chunk import TableChunk, check_reader_args
from imu_tui.io.csvreader import TableReader
from imu_tui.io.profiles import SensorProfile
from imu_tui.io.rawlog import RawLogReader
from imu_tui.io.sniff import has_device_lines, is_raw_log

__all__ = ["TableChunk", "TableReader", "RawLogReader", "open_table"]


def open_table(
    path: str | os.PathLike,
    rate_hz: float | None = None,
    sensor: str | SensorProfile | None = None,
    chunk_rows: int = 65536,
    extras: bool = False,
    columns: str | dict[str, str] | None = None,
    units: str | dict[str, str] | None = None,
    time_unit: str | None = None,
    name: str | None = None,
    temperature: bool = False,
) -> TableReader | RawLogReader:
    """Open a CSV table (or a raw serial log) for chunked reading; DataError
    ``file:line: what`` on bad input.

    A file of device lines (``A: … G: …``, ``!ANG:…``, plain numbers without a
    header, ...) is read by ``imu_tui.io.rawlog.RawLogReader`` (same chunks,
    ``rate_hz`` for the time, ``sensor`` or the line format's profile).

    Args:
        path: the CSV or log (optionally gzip-compressed).
        rate_hz: sample rate, Hz, for files without a time column.
        sensor: profile spec (``"minimu9v5"``) or profile for ``*_raw`` columns;
            default: the sidecar's ``sensor``.
        chunk_rows: about this many rows per chunk.
        extras: also parse ``seq`` and the raw-count columns of a file that has SI
            columns (``chunk.seq``, ``chunk.accel_raw``, ``chunk.gyro_raw``); off by
            default because the pipeline needs neither and parsing them costs time.
        columns: ``--columns`` (``"t=Time,ax=AccX,..."``, names or 1-based
            positions): a file of numbers separated by ``,``, ``;`` or tab without
            a header is then a table too (``imu_tui.io.columns``).
        units: ``--units`` (``"accel=g,gyro=rad/s,time=ms"``); time_unit:
            ``--time-unit`` (``s``, ``ms``, ``us``, ``ns``). Both override the header.
        name: what messages call the file (default ``path``; a pipe's spool
            from ``imu_tui.io.spool`` is named ``<stdin>`` or the FIFO's path).
        temperature: also read a CSV's ``temp``/``temperature`` column (``chunk.temp``;
            a raw log has none).
    """
    check_reader_args(rate_hz, chunk_rows)
    named = bool(columns) and not has_device_lines(path)
    if not named and is_raw_log(path):
        return RawLogReader(
            path,
            rate_hz=rate_hz,
            sensor=sensor,
            chunk_rows=chunk_rows,
            units=units,
            time_unit=time_unit,
            name=name,
        )
    return TableReader(
        path,
        rate_hz=rate_hz,
        sensor=sensor,
        chunk_rows=chunk_rows,
        extras=extras,
        columns=columns,
        units=units,
        time_unit=time_unit,
        name=name,
        temperature=temperature,
    )
