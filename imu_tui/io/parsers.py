"""Device lines -> raw sensor values, for every line format of interfaces.md.

Formats (the Pololu example sketches' own ``printf`` formats):

========  ===================================================================
``lsm6``    ``A: %6d %6d %6d    G: %6d %6d %6d`` (LSM6 Serial example)
``lsm303``  ``A: %6d %6d %6d    M: %6d %6d %6d`` (LSM303 Serial example; the
            accelerometer is left-aligned 12-bit: the profile shifts it)
``l3g``     ``G X: 188 Y: -10 Z: -47`` (L3G Serial example; gyro only)
``ahrs``    ``!ANG:r,p,y`` with optional ``,AN:g0,g1,g2,a0,a1,a2,m0,m1,m2``
            (MinIMU-9 AHRS sketch; angles in degrees)
``csv``     plain numbers ``ax,ay,az[,gx,gy,gz]`` with an optional leading time,
            comma / space / tab / semicolon separated (see ``_split_numbers``)
``plotter`` Arduino Serial Plotter ``label:value`` pairs (``ax:0.1,ay:0,az:9.8``)
========  ===================================================================

``LineParser`` detects the format on the first data line and then holds the
stream to it (a line of another shape is an error, which is what garbage or a
cut line usually looks like). Text lines that are no data -- banners, the
sketches' ``Failed to detect and initialize IMU!`` -- are device messages.
Nothing here raises on bad bytes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

Kind = Literal["data", "message", "error"]
Vec3 = tuple[float, float, float]

FORMATS = ("lsm6", "lsm303", "l3g", "ahrs", "csv", "plotter")

# sensor profile implied by each format (used when --sensor is not given)
DEFAULT_PROFILE = {
    "lsm6": "minimu9v5",
    "lsm303": "minimu9v2",
    "l3g": "minimu9v2",
    "ahrs": "minimu9-ahrs",
    "csv": "si",
    "plotter": "si",
}

_INT = r"([+-]?\d+)"
_NUM = r"([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
_RE_LSM6 = re.compile(rf"A:\s*{_INT}\s+{_INT}\s+{_INT}\s+G:\s*{_INT}\s+{_INT}\s+{_INT}")
_RE_LSM303 = re.compile(rf"A:\s*{_INT}\s+{_INT}\s+{_INT}\s+M:\s*{_INT}\s+{_INT}\s+{_INT}")
_RE_L3G = re.compile(rf"G\s+X:\s*{_INT}\s+Y:\s*{_INT}\s+Z:\s*{_INT}")
_RE_AHRS = re.compile(rf"!ANG:{_NUM},{_NUM},{_NUM}(?:,AN:(.*))?")
_RE_NUMS = re.compile(rf"{_NUM}(?:(?:\s*[,;]\s*|\s+){_NUM})*")
_RE_NUM_ONE = re.compile(_NUM)
_RE_SPLIT = re.compile(r"\s*[,;]\s*|\s+")
_RE_PAIR = re.compile(rf"\s*([A-Za-z_][\w.\-]*)\s*:\s*{_NUM}\s*")
_RE_PAIR_SEP = re.compile(r"[,\t ]+")
_RE_WORD = re.compile(r"[A-Za-z]{3,}")
_RE_PRINTABLE = re.compile(r"[\x20-\x7e\t]+")
# shapes that announce a data line: a cut or corrupted one is an error, not a message
_RE_DATA_START = re.compile(r"\s*(A:|G\s+X:|!ANG|!|[+-]?\d|[+-]?\.\d)")

_ACCEL_PREFIXES = {"a", "acc", "accel", "accelerometer", "acceleration", "lin", "linacc"}
_GYRO_PREFIXES = {"g", "gyr", "gyro", "gyroscope", "w", "omega", "rate"}
_MAG_PREFIXES = {"m", "mag", "magnetometer", "compass"}


@dataclass(frozen=True, slots=True)
class ParsedLine:
    """One device line, classified.

    Attributes:
        kind: ``"data"``, ``"message"`` (banner, "Failed to ...") or ``"error"``.
        accel: (3,) accelerometer values as printed (counts, or m/s^2 for csv), or None.
        gyro: (3,) gyro values as printed (counts, or rad/s for csv), or None.
        fmt: the line format (one of ``FORMATS``) for data and malformed data; None else.
        text: the line as text (undecodable bytes replaced); for errors, what is wrong.
        mag: (3,) magnetometer values as printed, or None.
        angles_deg: (roll, pitch, yaw) in degrees (``ahrs``), or None.
        time: device time stamp as printed (csv with a leading time column), or None.
    """

    kind: Kind
    accel: Vec3 | None = None
    gyro: Vec3 | None = None
    fmt: str | None = None
    text: str = ""
    mag: Vec3 | None = None
    angles_deg: Vec3 | None = None
    time: float | None = None


def _ints(m: re.Match, first: int) -> Vec3:
    return (float(m.group(first)), float(m.group(first + 1)), float(m.group(first + 2)))


def _parse_lsm6(text: str) -> ParsedLine | None:
    m = _RE_LSM6.fullmatch(text)
    if m is None:
        return None
    return ParsedLine("data", accel=_ints(m, 1), gyro=_ints(m, 4), fmt="lsm6", text=text)


def _parse_lsm303(text: str) -> ParsedLine | None:
    m = _RE_LSM303.fullmatch(text)
    if m is None:
        return None
    return ParsedLine("data", accel=_ints(m, 1), mag=_ints(m, 4), fmt="lsm303", text=text)


def _parse_l3g(text: str) -> ParsedLine | None:
    m = _RE_L3G.fullmatch(text)
    if m is None:
        return None
    return ParsedLine("data", gyro=_ints(m, 1), fmt="l3g", text=text)


def _parse_ahrs(text: str) -> ParsedLine | None:
    m = _RE_AHRS.fullmatch(text)
    if m is None:
        return None
    angles = _ints(m, 1)
    analog = m.group(4)
    if analog is None:
        return ParsedLine("data", angles_deg=angles, fmt="ahrs", text=text)
    parts = analog.split(",")
    if len(parts) not in (6, 9) or not all(_RE_NUM_ONE.fullmatch(p) for p in parts):
        return None
    v = [float(p) for p in parts]
    mag = (v[6], v[7], v[8]) if len(v) == 9 else None
    return ParsedLine(
        "data",
        gyro=(v[0], v[1], v[2]),  # AN[0..2]: gyro counts
        accel=(v[3], v[4], v[5]),  # AN[3..5]: accelerometer, 256 counts per g
        mag=mag,
        angles_deg=angles,
        fmt="ahrs",
        text=text,
    )


# number of plain numbers -> (has leading time, has gyro, has mag)
_CSV_LAYOUT = {
    3: (False, False, False),
    4: (True, False, False),
    6: (False, True, False),
    7: (True, True, False),
    9: (False, True, True),
    10: (True, True, True),
}


def value_cells(text: str) -> list[str]:
    """The cells of a plain-number line, split at commas, semicolons or blanks
    (``"1, 2 3"`` -> ``["1", "2", "3"]``)."""
    return _RE_SPLIT.split(text.strip())


def count_values(text: str) -> int:
    """How many values a plain-number line holds (``"1, 2 3"`` -> 3)."""
    return len(value_cells(text))


def _split_numbers(text: str) -> list[float] | None:
    """Plain numbers: 3 = a; 4 = t,a; 6 = a,g; 7 = t,a,g; 9 = a,g,m; 10 = t,a,g,m;
    11 or more = a,g,m then extra columns (ignored; e.g. the device times at the end
    of the pololu-sensors log). Other counts are not a csv line."""
    if _RE_NUMS.fullmatch(text.strip()) is None:
        return None
    return [float(p) for p in value_cells(text)]


def _parse_csv(text: str) -> ParsedLine | None:
    v = _split_numbers(text)
    if v is None:
        return None
    n = len(v)
    if n >= 11:
        layout = (False, True, True)
    elif n in _CSV_LAYOUT:
        layout = _CSV_LAYOUT[n]
    else:
        return None
    has_t, has_g, has_m = layout
    i = 1 if has_t else 0
    accel = (v[i], v[i + 1], v[i + 2])
    gyro = (v[i + 3], v[i + 4], v[i + 5]) if has_g else None
    mag = (v[i + 6], v[i + 7], v[i + 8]) if has_m else None
    return ParsedLine(
        "data",
        accel=accel,
        gyro=gyro,
        mag=mag,
        fmt="csv",
        text=text,
        time=v[0] if has_t else None,
    )


def _plotter_slot(label: str) -> tuple[str, int] | None:
    """``ax`` / ``acc_x`` / ``AccelX`` / ``gyro.z`` -> ("accel", 0) / ... ; None if unknown."""
    key = re.sub(r"[^a-z0-9]", "", label.lower())
    if len(key) < 2 or key[-1] not in "xyz":
        return None
    prefix, axis = key[:-1], "xyz".index(key[-1])
    if prefix in _ACCEL_PREFIXES:
        return "accel", axis
    if prefix in _GYRO_PREFIXES:
        return "gyro", axis
    if prefix in _MAG_PREFIXES:
        return "mag", axis
    return None


def _parse_plotter(text: str) -> ParsedLine | None:
    items = [p for p in _RE_PAIR_SEP.split(text.strip()) if p]
    # "ax: 1.0" splits into "ax:" and "1.0": glue a bare value back onto its label
    merged: list[str] = []
    for item in items:
        if merged and merged[-1].endswith(":"):
            merged[-1] += item
        else:
            merged.append(item)
    values: dict[str, list[float]] = {}
    for item in merged:
        m = _RE_PAIR.fullmatch(item)
        if m is None:
            return None
        slot = _plotter_slot(m.group(1))
        if slot is not None:
            values.setdefault(slot[0], [float("nan")] * 3)[slot[1]] = float(m.group(2))
    if not merged:
        return None
    if "accel" not in values and "gyro" not in values:
        return ParsedLine("message", text=text)  # e.g. "temp:25.0": not ours to plot
    vec = {k: (v[0], v[1], v[2]) for k, v in values.items()}
    return ParsedLine(
        "data",
        accel=vec.get("accel"),
        gyro=vec.get("gyro"),
        mag=vec.get("mag"),
        fmt="plotter",
        text=text,
    )


_PARSERS = {
    "lsm6": _parse_lsm6,
    "lsm303": _parse_lsm303,
    "l3g": _parse_l3g,
    "ahrs": _parse_ahrs,
    "csv": _parse_csv,
    "plotter": _parse_plotter,
}


def _guess_format(text: str) -> str | None:
    """Which format a (possibly malformed) data line was meant to be, for the message."""
    s = text.lstrip()
    if s.startswith("A:"):
        return "lsm303" if "M:" in s else "lsm6"
    if s.startswith("G") and "X:" in s:
        return "l3g"
    if s.startswith("!"):
        return "ahrs"
    if ":" in s:
        return "plotter"
    return "csv"


def _decode(line: bytes) -> tuple[str, str | None]:
    """bytes -> (text, problem); problem names NUL / non-UTF-8 / control bytes."""
    try:
        text = line.decode("utf-8")
    except UnicodeDecodeError:
        return line.decode("utf-8", errors="replace"), "non-UTF-8 bytes (wrong baud rate?)"
    if "\x00" in text:
        return text.replace("\x00", "\\0"), "NUL bytes (wrong baud rate?)"
    if _RE_PRINTABLE.fullmatch(text) is None and not text.isprintable():
        return text, "control characters"
    return text, None


def parse_line(line: bytes | str, fmt: str | None = None) -> ParsedLine:
    """Classify one line (without its terminator).

    ``fmt`` None tries every format (most specific first); a format name accepts
    only that format as data. Never raises.
    """
    if isinstance(line, bytes | bytearray):
        text, problem = _decode(bytes(line))
    else:
        text, problem = line, None
    text = text.strip()
    if problem is not None:
        return ParsedLine("error", fmt=fmt, text=f"{problem}: {text[:60]!r}")
    if not text:
        return ParsedLine("error", fmt=fmt, text="empty line")
    order = FORMATS if fmt is None else (fmt,)
    for name in order:
        parsed = _PARSERS[name](text)
        if parsed is not None:
            return parsed
    if text.lower().startswith("failed"):
        return ParsedLine("message", text=text)
    looks_like_data = _RE_DATA_START.match(text) is not None
    wordy = _RE_WORD.search(text) is not None
    letters = sum(c.isalnum() or c in " .,:;!?-_()'/%=+#*" for c in text)
    if not looks_like_data and wordy and letters >= 0.8 * len(text):
        return ParsedLine("message", text=text)
    if fmt is not None:
        for other in FORMATS:
            if other != fmt and _PARSERS[other](text) is not None:
                return ParsedLine(
                    "error", fmt=fmt, text=f"{other} line in a {fmt} stream: {text[:60]!r}"
                )
    guess = fmt or (_guess_format(text) if looks_like_data else None)
    if guess is None:
        return ParsedLine("error", text=f"unrecognised line: {text[:60]!r}")
    return ParsedLine("error", fmt=guess, text=f"malformed {guess} line: {text[:60]!r}")


class LineParser:
    """Per-stream parser: detects the format on the first data line, then keeps it.

    Attributes:
        fmt: the detected (or forced) format, None until the first data line.
        n_values: for ``csv``, the number of columns of the first data line
            (a line with another count is an error: usually a cut line), except
            that a second data line with more numbers than the first takes over:
            the first was cut at the start of the stream (``relocked`` says so,
            ``(first count, stream count)``; the first stays a data line, which
            the caller may drop).
        counts: ``{"data": n, "message": n, "error": n}`` so far.
    """

    def __init__(self, fmt: str | None = None) -> None:
        if fmt is not None and fmt not in FORMATS:
            raise ValueError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
        self.fmt = fmt
        self.n_values: int | None = None
        self.counts = {"data": 0, "message": 0, "error": 0}
        self.relocked: tuple[int, int] | None = None  # (cut count, stream count), see parse

    @property
    def default_profile(self) -> str | None:
        """Sensor profile implied by the detected format (None before detection)."""
        return DEFAULT_PROFILE.get(self.fmt) if self.fmt else None

    def parse(self, line: bytes | str) -> ParsedLine:
        """Classify one line of this stream (see ``parse_line``)."""
        parsed = parse_line(line, self.fmt)
        if parsed.kind == "data":
            if self.fmt is None:
                self.fmt = parsed.fmt
            if self.fmt == "csv":
                n = count_values(parsed.text)
                if self.n_values is None:
                    self.n_values = n
                elif (
                    n > self.n_values
                    and n in _CSV_LAYOUT  # not 11+: two lines run together are not a layout
                    and self.counts["data"] == 1
                    and self.relocked is None
                ):
                    # the first line had fewer numbers than the second: it was cut (a
                    # capture or a connect that began inside a line); the stream is this
                    self.relocked = (self.n_values, n)
                    self.n_values = n
                elif n != self.n_values:
                    parsed = ParsedLine(
                        "error",
                        fmt="csv",
                        text=f"{n} numbers where the stream has {self.n_values}: "
                        f"{parsed.text[:60]!r}",
                    )
        self.counts[parsed.kind] += 1
        return parsed
