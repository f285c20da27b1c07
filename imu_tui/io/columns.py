"""What a CSV header means: which column is time, acceleration, gyro, truth.

``map_columns(header)`` turns the header's names (as written, e.g.
``["t_s", "ax_mps2", "AY_MPS2", "notes"]``) into a :class:`ColumnMap`: the used
columns with their index in a row, the field and axis they fill and the scale
to SI units. Names are case-insensitive; the first of a repeated name counts;
unknown names are ignored. Recognised (interfaces.md "Recordings"):

- time: the first of ``TIME_COLUMNS`` present (``t_s``, ``time``, ``t``,
  ``time_s`` in s; ``t_ms``, ``time_ms`` in ms);
- acceleration: the first unit of ``ACCEL_UNITS`` with any axis present:
  ``a?_mps2`` (m/s^2), ``a?_g`` (× 9.80665), ``a?_raw`` (counts: a sensor
  profile converts them);
- gyro: likewise ``g?_radps``, ``g?_dps`` (× π/180), ``g?_raw``; NaN allowed;
- with ``extras``: ``seq`` and the ``a?_raw``/``g?_raw`` counts beside SI
  columns (returned, not converted);
- truth: ``v?_true_mps`` (m/s), ``a?_true_mps2`` (m/s^2).

Other tools' spellings (``recognise``), used for what the names above leave
unfilled: a name is lower-cased, a ``#`` and quotes dropped, a unit taken from
brackets (``Time (s)``, ``a_RS_S_x [m s^-2]``), from ``in ms`` or from a unit
suffix (``acc_x_g``, ``timestamp_ms``), and the rest reduced to letters and
digits (``Accelerometer X`` -> ``accelerometerx``). Then:

- time: ``t``, ``time``, ``timestamp``, ``ts``, ``elapsed``, ``millis`` (ms),
  ``micros`` (us), ``time since start``...; units s, ms, us, ns; a
  ``date``/``datetime`` column of ISO 8601 text is time too (``iso``);
- a prefix in ``ACCEL_PREFIXES`` / ``GYRO_PREFIXES`` / ``MAG_PREFIXES`` and a
  last letter x, y, z: ``AccX``, ``acc_x``, ``Accelerometer X (g)``,
  ``a_RS_S_x``, ``scaledAccelX``, ``Gyroscope X (deg/s)``, ``gyr_x``,
  ``w_RS_S_x``; units g, mg, m/s^2 (``mps2``, ``m/s²``, ``m s^-2``) and deg/s
  (``dps``, ``°/s``), rad/s (``rad s^-1``), mdps; ``raw``/``counts``/``lsb``
  are counts;
- ``temp``, ``temperature`` (recognised, not used).

The first group (time, or three axes of one prefix and unit) in header order
wins. ``overrides`` (``--columns t=Time,ax=AccX,...``: a name or a 1-based
``#N``) name columns outright and ``units`` (``--units accel=g,gyro=dps,time=ms``)
set units (over what a header states); a unit still unknown is left to the
reader (``ColumnMap.unknown``), which guesses it from the data or refuses.
``ColumnMap.note`` says in one line what was chosen. One column in two slots
(``ax=2,ay=2``), a key given twice and ``--time-unit`` against ``--units
time=…`` are ValueErrors (usage errors); ``group_overrides`` resolves a two-row
header's ``GROUP/NAME`` and refuses a name that several columns have.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from typing import Any

from imu_tui.io.profiles import STANDARD_GRAVITY
from imu_tui.units import RAD_PER_DEG, RAD_PER_MDEG

TIME_COLUMNS: tuple[tuple[str, float], ...] = (
    ("t_s", 1.0),
    ("time", 1.0),
    ("t", 1.0),
    ("time_s", 1.0),
    ("t_ms", 1e-3),
    ("time_ms", 1e-3),
)
ACCEL_UNITS: tuple[tuple[str, float | None], ...] = (
    ("mps2", 1.0),
    ("g", STANDARD_GRAVITY),
    ("raw", None),  # needs a sensor profile
)
GYRO_UNITS: tuple[tuple[str, float | None], ...] = (
    ("radps", 1.0),
    ("dps", RAD_PER_DEG),
    ("raw", None),
)
AXES = ("x", "y", "z")
# a lower-case name of a recording's column: its presence makes a first line a header
_KNOWN_COLUMN = re.compile(
    r"^(t_s|time|t|time_s|t_ms|time_ms|seq|[ag][xyz]_(mps2|g|raw|radps|dps)|"
    r"[av][xyz]_true_mps2?)$"
)


def is_known_column(name: str) -> bool:
    """``name`` (lower case, stripped) is a column of a recording, e.g. ``ax_mps2``."""
    return _KNOWN_COLUMN.match(name) is not None


@dataclass
class Column:
    """One used column.

    Attributes:
        index: its position in a row (0-based).
        name: its name as written (``seq`` and the unit names: lower case).
        kind: the field it fills: ``"time"``, ``"seq"``, ``"accel"``, ``"gyro"``,
            ``"accel_raw"``, ``"gyro_raw"`` (counts to convert),
            ``"accel_raw_extra"``, ``"gyro_raw_extra"`` (counts beside SI
            columns), ``"vtrue"``, ``"atrue"``.
        axis: 0, 1, 2 for x, y, z (0 for time and seq).
        scale: value × scale is SI (s, m/s^2, rad/s); 1.0 for counts.
        allow_nan: NaN cells are accepted (gyro columns).
    """

    index: int
    name: str
    kind: str
    axis: int = 0
    scale: float = 1.0
    allow_nan: bool = False
    iso: bool = False  # time as ISO 8601 text (the reader decides from the data)


@dataclass
class ColumnMap:
    """What a header means (see the module docstring).

    Attributes:
        cols: the used columns in the order they are parsed: time, seq,
            acceleration, gyro, raw extras, truth.
        time: the time column's name as written, or None.
        accel: the acceleration unit (``"mps2"``, ``"g"``, ``"raw"``), or None.
        gyro: the gyro unit (``"radps"``, ``"dps"``, ``"raw"``), or None.
        raw: raw-count extras were found (only with ``extras``).
        truth: any truth column was found.
        need_profile: acceleration or gyro is in counts: a sensor profile is needed.
        units: the unit chosen per field (``{"time": "s", "accel": "g", "gyro":
            "deg/s"}``; ``"?"`` while unknown, ``"counts"`` for raw).
        unknown: fields (``"time"``, ``"accel"``, ``"gyro"``) whose unit neither
            the header nor ``units`` states (their columns' scale is 1.0 until the
            reader settles it with :meth:`set_unit`).
        labels: per field, the header names used (for ``note``).
    """

    cols: list[Column] = field(default_factory=list)
    time: str | None = None
    accel: str | None = None
    gyro: str | None = None
    raw: bool = False
    truth: bool = False
    need_profile: bool = False
    units: dict[str, str] = field(default_factory=dict)
    unknown: list[str] = field(default_factory=list)
    labels: dict[str, list[str]] = field(default_factory=dict)

    def set_unit(self, what: str, unit: str) -> None:
        """Settle the unit of field ``what`` (``"accel"``...) to a canonical
        ``unit`` (``"g"``, ``"m/s^2"``, ``"deg/s"``, ``"counts"``, ``"ms"``...)."""
        scale = UNIT_SCALES[what][unit]
        for c in self.cols:
            if c.kind in (what, f"{what}_raw"):
                c.kind = what if scale is not None else f"{what}_raw"
                c.scale = 1.0 if scale is None else scale
        self.units[what] = unit
        if what in ("accel", "gyro"):
            setattr(self, what, SUMMARY_UNIT[unit])
        self.need_profile = any(c.kind in ("accel_raw", "gyro_raw") for c in self.cols)
        if what in self.unknown:
            self.unknown.remove(what)

    @property
    def note(self) -> str:
        """What was chosen, in one line: ``t=Time (s) [s], ax..az=Accelerometer
        X..Z (g) [g], gx..gz=Gyroscope X..Z (deg/s) [deg/s]``."""
        parts = []
        for what, short in (("time", "t"), ("accel", "a"), ("gyro", "g")):
            names = self.labels.get(what)
            if not names:
                continue
            unit = self.units.get(what, "?")
            if what == "time":
                parts.append(f"t={names[0]} [{unit}]")
                continue
            axes = [c.axis for c in self.cols if c.kind in (what, f"{what}_raw")]
            keys = f"{short}{AXES[axes[0]]}" + (
                f"..{short}{AXES[axes[-1]]}" if len(axes) > 1 else ""
            )
            parts.append(f"{keys}={_span(names)} [{unit}]")
        return ", ".join(parts)

    def summary(self) -> dict[str, Any]:
        """``{"time": "t_s", "accel": "mps2", "gyro": "radps", "truth": True}``
        (and ``"raw": True`` before ``"truth"`` when raw extras were found)."""
        out: dict[str, Any] = {"time": self.time, "accel": self.accel, "gyro": self.gyro}
        if self.raw:
            out["raw"] = True
        out["truth"] = self.truth
        return out


def _span(names: list[str]) -> str:
    """``["Acc X (g)", "Acc Y (g)", "Acc Z (g)"]`` -> ``Acc X..Z (g)``; else ``a..c``."""
    if len(names) == 1:
        return names[0]
    first, last = names[0], names[-1]
    pre = len(os.path.commonprefix([first, last]))
    post = len(os.path.commonprefix([first[::-1], last[::-1]]))
    if len(first) == len(last) == pre + post + 1:
        return f"{first[: pre + 1]}..{last[pre:]}"
    return f"{first}..{last}"


def _units(
    m: ColumnMap,
    names: dict[str, int],
    prefix: str,
    units: tuple[tuple[str, float | None], ...],
    kind: str,
    allow_nan: bool,
) -> str | None:
    """Add the axes of the first unit present (``{prefix}{axis}_{unit}``); its unit or None."""
    for unit, scale in units:
        present = [(a, f"{prefix}{a}_{unit}") for a in AXES if f"{prefix}{a}_{unit}" in names]
        if present:
            m.need_profile |= scale is None
            k = kind if scale is not None else f"{kind}_raw"
            for a, n in present:
                m.cols.append(Column(names[n], n, k, AXES.index(a), scale or 1.0, allow_nan))
            m.labels[kind] = [n for _, n in present]
            m.units[kind] = _LEGACY_UNIT[unit]
            return unit
    return None


_LEGACY_UNIT = {"mps2": "m/s^2", "g": "g", "raw": "counts", "radps": "rad/s", "dps": "deg/s"}
# canonical unit -> the scale to SI (None: counts for a sensor profile)
UNIT_SCALES: dict[str, dict[str, float | None]] = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9},
    "accel": {"m/s^2": 1.0, "g": STANDARD_GRAVITY, "mg": STANDARD_GRAVITY / 1000.0, "counts": None},
    "gyro": {
        "rad/s": 1.0,
        "deg/s": RAD_PER_DEG,
        "mdeg/s": RAD_PER_MDEG,
        "counts": None,
    },
}
SUMMARY_UNIT = {
    "m/s^2": "mps2",
    "g": "g",
    "mg": "mg",
    "counts": "raw",
    "rad/s": "radps",
    "deg/s": "dps",
    "mdeg/s": "mdps",
}
# spellings (lower case, no blanks; "°" as "deg", "²" as "^2", "µ" as "u") -> canonical
_UNIT_SPELLINGS: dict[str, tuple[str, str]] = {}
for _what, _unit, _spellings in (
    ("time", "s", "s sec secs second seconds"),
    ("time", "ms", "ms msec millis millisecond milliseconds"),
    ("time", "us", "us usec micros microsecond microseconds"),
    ("time", "ns", "ns nsec nanos nanosecond nanoseconds"),
    ("accel", "m/s^2", "m/s^2 m/s2 mps2 ms2 ms^-2 m/s/s ms-2 m/sec^2 meters/s^2"),
    ("accel", "g", "g gs g0"),
    ("accel", "mg", "mg milli-g"),
    ("gyro", "rad/s", "rad/s rads radps rads^-1 rad/sec rads-1"),
    ("gyro", "deg/s", "deg/s degs degps dps deg/sec degree/s degrees/s degs^-1"),
    ("gyro", "mdeg/s", "mdps mdeg/s"),
):
    for _sp in _spellings.split():
        _UNIT_SPELLINGS[_sp] = (_what, _unit)
_RAW_SPELLINGS = frozenset({"raw", "counts", "count", "lsb", "adc", "cnt", "digits"})

ACCEL_PREFIXES = frozenset(
    {"a", "acc", "accl", "accel", "accelerometer", "acceleration", "arss", "scaledaccel", "imuacc"}
)
GYRO_PREFIXES = frozenset(
    {"g", "gyr", "gyro", "gyroscope", "w", "omega", "wrss", "scaledgyro", "angvel",
     "angularvelocity", "angularrate", "gyrorate", "imugyr", "imugyro"}
)  # fmt: skip
MAG_PREFIXES = frozenset({"m", "mag", "magn", "magnetometer", "compass", "scaledmag"})
TIME_KEYS: dict[str, str | None] = {
    # name -> the unit the name itself implies (None: see the header's unit)
    "t": None, "time": None, "timestamp": None, "ts": None, "times": None, "elapsed": None,
    "elapsedtime": None, "timesincestart": None, "sampletime": None, "systime": None,
    "millis": "ms", "micros": "us", "date": None, "datetime": None, "utc": None,
}  # fmt: skip
_DATE_KEYS = frozenset({"date", "datetime", "utc"})
_RE_BRACKET = re.compile(r"^(.*?)[\s_]*[(\[{]([^)\]}]*)[)\]}]\s*$")
_RE_IN_UNIT = re.compile(r"^(.*?)\s+in\s+(\S+)\s*$")


def normalise_unit(text: str) -> str:
    """A unit as written -> the key of ``_UNIT_SPELLINGS`` (``"m s^-2"`` -> ``ms^-2``)."""
    u = text.strip().lower()
    for a, b in (("°", "deg"), ("²", "^2"), ("µ", "u"), ("μ", "u"), ("**", "^"), (" ", "")):
        u = u.replace(a, b)
    return u


@dataclass(frozen=True)
class Recognised:
    """What one header name means (``recognise``).

    Attributes:
        what: ``"time"``, ``"date"`` (time as text), ``"accel"``, ``"gyro"``,
            ``"mag"`` or ``"temp"``.
        axis: 0, 1, 2 (0 for time and temperature).
        unit: the canonical unit the name states (``"g"``, ``"ms"``,
            ``"counts"``...), or None.
        prefix: the name without axis and unit (``"accelerometer"``): axes of one
            prefix and unit form a group.
    """

    what: str
    axis: int = 0
    unit: str | None = None
    prefix: str = ""


def _unit_of(what: str, text: str | None) -> str | None:
    """The canonical unit of field ``what`` written as ``text``, or None."""
    if text is None:
        return None
    u = normalise_unit(text)
    if u in _RAW_SPELLINGS and what in ("accel", "gyro"):
        return "counts"
    found = _UNIT_SPELLINGS.get(u)
    if found is not None and found[0] == ("time" if what == "date" else what):
        return found[1]
    return None


def recognise(name: str) -> Recognised | None:
    """What another tool's column name means, or None (see the module docstring)."""
    text = name.strip().strip("\"'").lstrip("#").strip().lower()
    unit_text: str | None = None
    m = _RE_BRACKET.match(text) or _RE_IN_UNIT.match(text)
    if m is not None:
        text, unit_text = m.group(1), m.group(2)
    tokens = [t for t in re.split(r"[\s_\-.:]+", text) if t]
    if unit_text is None and len(tokens) > 1:
        last = normalise_unit(tokens[-1])
        if last in _UNIT_SPELLINGS or last in _RAW_SPELLINGS:
            unit_text, tokens = tokens[-1], tokens[:-1]
    key = re.sub(r"[^a-z0-9]", "", "".join(tokens))
    if not key:
        return None
    if key in TIME_KEYS:
        what = "date" if key in _DATE_KEYS else "time"
        unit = _unit_of(what, unit_text) or TIME_KEYS[key]
        return Recognised(what, 0, unit, key)
    if key.startswith("temp"):
        return Recognised("temp", 0, None, key)
    if len(key) >= 2 and key[-1] in "xyz":
        prefix, axis = key[:-1], "xyz".index(key[-1])
        for what, prefixes in (("accel", ACCEL_PREFIXES), ("gyro", GYRO_PREFIXES)):
            if prefix in prefixes:
                return Recognised(what, axis, _unit_of(what, unit_text), prefix)
        if prefix in MAG_PREFIXES:
            return Recognised("mag", axis, None, prefix)
    return None


def parse_assignments(text: str | None, option: str) -> dict[str, str]:
    """``"t=Time,ax=AccX"`` -> ``{"t": "Time", "ax": "AccX"}``; ValueError naming
    ``option`` on an item that is not ``key=value``. None or "" -> {}."""
    out: dict[str, str] = {}
    for item in filter(None, (s.strip() for s in (text or "").split(","))):
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise ValueError(f"{option}: {item!r} is not key=value")
        key = key.strip().lower()
        if key in out:  # the last would win silently
            raise ValueError(
                f"{option}: {key} given twice ({key}={out[key]}, {key}={value.strip()})"
            )
        out[key] = value.strip()
    return out


_ORDER = {k: i for i, k in enumerate(("time", "seq", "accel", "accel_raw", "gyro", "gyro_raw"))}
COLUMN_KEYS = ("t", "ax", "ay", "az", "gx", "gy", "gz")
UNIT_KEYS = ("time", "accel", "gyro")


def column_options(
    columns: str | dict[str, str] | None,
    units: str | dict[str, str] | None,
    time_unit: str | None = None,
) -> tuple[dict[str, str], dict[str, str]]:
    """``--columns``, ``--units`` and ``--time-unit`` (text or dicts) as the
    ``overrides`` and canonical ``units`` of ``map_columns``; UsageError on a bad one."""
    from imu_tui.errors import UsageError

    try:
        overrides = (
            columns if isinstance(columns, dict) else parse_assignments(columns, "--columns")
        )
        given = units if isinstance(units, dict) else parse_assignments(units, "--units")
        if time_unit:
            said = given.get("time")
            if said is not None and check_units({"time": said}) != check_units({"time": time_unit}):
                raise ValueError(
                    f"--time-unit {time_unit} conflicts with --units time={said}: give one"
                )
            given = {**given, "time": time_unit}
        return {k.lower(): v for k, v in overrides.items()}, check_units(given)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def check_units(units: dict[str, str]) -> dict[str, str]:
    """``--units`` as canonical units (``{"accel": "g", "gyro": "deg/s"}``);
    ValueError naming a key or unit that is not one."""
    out: dict[str, str] = {}
    for key, text in units.items():
        if key not in UNIT_KEYS:
            raise ValueError(f"--units: unknown key {key!r}; use {', '.join(UNIT_KEYS)}")
        unit = _unit_of(key, text)
        if unit is None:
            choices = ", ".join(UNIT_SCALES[key])
            raise ValueError(f"--units: {key}={text} is not a unit of {key} ({choices})")
        out[key] = unit
    return out


def _find(header: list[str], spec: str) -> int:
    """The index of ``--columns`` value ``spec``: a name as written (any case) or
    a 1-based position (``3``, ``#3``); ValueError listing the columns found."""
    digits = spec.lstrip("#")
    if digits.isdigit() and not any(h == spec for h in header):
        i = int(digits) - 1
        if 0 <= i < len(header):
            return i
        raise ValueError(f"--columns: column {spec} is beyond the {len(header)} columns")
    for i, h in enumerate(header):
        if h.lower() == spec.lower():
            return i
    raise ValueError(f"--columns: no column {spec!r}; found {found_list(header)}")


def found_list(header: list[str], limit: int = 16, groups: list[str] | None = None) -> str:
    """The header's names for a message: ``Time, AccX, ... (40 in all)``; an
    empty name is ``(unnamed)``; with a two-row header's ``groups``
    ``left_sensor/acc_x, ...``."""
    names = [
        f"{g}/{h}" if g and h else h or "(unnamed)"
        for g, h in zip(groups or [""] * len(header), header, strict=True)
    ]
    shown = ", ".join(names[:limit])
    return shown + (f", ... ({len(header)} in all)" if len(header) > limit else "")


COLUMNS_HINT = (
    "--columns t=NAME,ax=NAME,ay=NAME,az=NAME[,gx=NAME,gy=NAME,gz=NAME] (or 1-based positions)"
)


def _add(m: ColumnMap, what: str, picks: list[tuple[int, int, str]], unit: str | None) -> None:
    """Columns (index, axis, name) of field ``what`` in ``unit`` (None: unknown yet)."""
    scale = UNIT_SCALES[what].get(unit) if unit is not None else 1.0
    kind = f"{what}_raw" if unit == "counts" else what
    for index, axis, name in picks:
        m.cols.append(Column(index, name, kind, axis, scale or 1.0, allow_nan=what == "gyro"))
    m.labels[what] = [n for _, _, n in picks]
    m.units[what] = unit or "?"
    if unit is None:
        m.unknown.append(what)
    if what == "time":
        m.time = picks[0][2]
    else:
        setattr(m, what, SUMMARY_UNIT[unit] if unit else "?")
        m.need_profile |= unit == "counts"


def _stated(what: str, name: str) -> str | None:
    """The unit of field ``what`` that column ``name`` states, or None."""
    r = recognise(name)
    return r.unit if r is not None and r.unit in UNIT_SCALES[what] else None


def _groups(header: list[str]) -> dict[str, list[tuple[int, int, str, str | None]]]:
    """Per field the first group of recognised names: [(index, axis, name, unit)].

    Time: the first time name (``time``, ``timestamp``...), else the first date
    column; acceleration and gyro: the axes of the first (prefix, unit) seen."""
    out: dict[str, list[tuple[int, int, str, str | None]]] = {}
    group: dict[str, tuple[str, str | None]] = {}
    dates: list[tuple[int, int, str, str | None]] = []
    for i, name in enumerate(header):
        r = recognise(name)
        if r is None or r.what in ("mag", "temp"):
            continue
        if r.what == "date":
            dates.append((i, 0, name, r.unit))
            continue
        if r.what == "time" and "time" in out:
            continue
        if group.setdefault(r.what, (r.prefix, r.unit)) != (r.prefix, r.unit):
            continue
        picks = out.setdefault(r.what, [])
        if all(a != r.axis for _, a, _, _ in picks):
            picks.append((i, r.axis, name, r.unit))
    if "time" not in out and dates:
        out["time"] = dates[:1]
    return out


_SHORT = {"time": "t", "accel": "a", "accel_raw": "a", "gyro": "g", "gyro_raw": "g"}


def _check_distinct(cols: list[Column], header: list[str]) -> None:
    """ValueError when ``--columns`` makes one column fill two slots (``ax=2,ay=2``,
    or the accelerometer's columns named as the gyro)."""
    keys: dict[int, list[str]] = {}
    for c in cols:
        short = _SHORT.get(c.kind)
        if short is not None:
            keys.setdefault(c.index, []).append("t" if short == "t" else short + AXES[c.axis])
    for index, used in keys.items():
        if len(used) > 1:
            raise ValueError(
                f"--columns: column {index + 1} ({header[index] or 'unnamed'}) is used for "
                f"{', '.join(used)}: each needs a column of its own"
            )


def group_overrides(
    header: list[str], groups: list[str] | None, overrides: dict[str, str]
) -> tuple[dict[str, str], str]:
    """``--columns`` values made unambiguous: (overrides, note for the mapping).

    - ``GROUP/NAME`` (a two-row header's upper and lower row, e.g.
      ``right_sensor/acc_x``) -> the column's 1-based position;
    - a bare name that several columns have (``acc_x`` under both groups, or a
      repeated name) is a ValueError asking for ``GROUP/NAME`` or a position;
    - with groups, a quantity not named (the gyro when only ``ax..az`` are
      named, or the other way round) follows the group of the named one: its
      columns under that group are added by position and ``note`` says so
      (``the gyro follows the accelerometer's group right_sensor``); ValueError
      when the named columns are under several groups or that group has none
      of the other quantity (a silent mix of two sensors otherwise).
    """
    out = dict(overrides)
    glist = ", ".join(dict.fromkeys(g for g in (groups or [])[1:] if g))
    for key, value in overrides.items():
        group, sep, name = value.partition("/")
        if groups and sep:
            hits = [
                i
                for i, (g, h) in enumerate(zip(groups, header, strict=True))
                if g.lower() == group.strip().lower() and h.lower() == name.strip().lower()
            ]
            if len(hits) != 1:
                raise ValueError(
                    f"--columns {key}={value}: {len(hits)} columns are {name.strip()!r} under "
                    f"{group.strip()!r} (groups: {glist})"
                )
            out[key] = str(hits[0] + 1)
            continue
        if value.lstrip("#").isdigit() and value not in header:
            continue  # a position
        hits = [i for i, h in enumerate(header) if h.lower() == value.lower()]
        if len(hits) > 1:
            if groups:
                under = ", ".join(groups[i] or "?" for i in hits)
                how = f"write GROUP/NAME, e.g. {key}={groups[hits[-1]]}/{header[hits[-1]]}"
            else:
                under = "columns " + ", ".join(str(i + 1) for i in hits)
                how = f"give its position, e.g. {key}={hits[-1] + 1}"
            raise ValueError(
                f"--columns {key}={value}: {len(hits)} columns are named {value!r} ({under}): {how}"
            )
    if not groups:
        return out, ""
    notes = []
    for what, other, short in (("accel", "gyro", "g"), ("gyro", "accel", "a")):
        keys = [f"{short}{a}" for a in AXES]
        named = [k for k in out if k[0] == ("a" if short == "g" else "g") and k != "t"]
        if not named or any(k in out for k in keys):
            continue
        idx = [_find(header, out[k]) for k in named]
        under = list(dict.fromkeys(groups[i] for i in idx))
        cols = [(i, r) for i, r in enumerate(map(recognise, header)) if r and r.what == other]
        if not cols:
            continue  # the file has none of the other quantity
        label = {"accel": "accelerometer", "gyro": "gyro"}
        if len(under) > 1:
            raise ValueError(
                f"--columns: the {label[what]} is under {', '.join(under)}: name the "
                f"{label[other]} too ({'=GROUP/NAME,'.join(keys)}=GROUP/NAME)"
            )
        mine = [(i, r) for i, r in cols if groups[i] == under[0]]
        first = (mine[0][1].prefix, mine[0][1].unit) if mine else None
        picks = {r.axis: i for i, r in reversed(mine) if (r.prefix, r.unit) == first}
        if len(picks) != 3:
            raise ValueError(
                f"--columns: the {label[what]} is under {under[0]}, which has no three "
                f"{label[other]} axes: name them ({'=GROUP/NAME,'.join(keys)}=GROUP/NAME)"
            )
        for axis, i in picks.items():
            out[keys[axis]] = str(i + 1)
        notes.append(f"the {label[other]} follows the {label[what]}'s group {under[0]}")
    return out, "; ".join(notes)


def map_columns(
    header: list[str],
    extras: bool = False,
    overrides: dict[str, str] | None = None,
    units: dict[str, str] | None = None,
) -> ColumnMap:
    """The :class:`ColumnMap` of a header row (names as written, in row order).

    Args:
        header: the header's cells, e.g. ``["t_s", "ax_mps2", "ay_mps2", "az_mps2"]``.
        extras: also use ``seq`` and raw counts beside SI columns.
        overrides: ``--columns`` as a dict (keys ``COLUMN_KEYS``, values a name
            or a 1-based position); ValueError naming a bad one.
        units: ``--units`` / ``--time-unit`` as canonical units (``check_units``);
            they override what the header states.

    A header without time or acceleration maps too (``time``/``accel`` None):
    whether that is an error is the reader's call.
    """
    overrides = overrides or {}
    units = units or {}
    bad = [k for k in overrides if k not in COLUMN_KEYS]
    if bad:
        raise ValueError(f"--columns: unknown key {bad[0]!r}; use {', '.join(COLUMN_KEYS)}")
    names = {n.lower(): i for i, n in reversed(list(enumerate(header))) if n}
    m = ColumnMap()
    if "t" not in overrides:
        for name, scale in TIME_COLUMNS:
            if name in names:
                m.cols.append(Column(names[name], header[names[name]], "time", scale=scale))
                m.time = header[names[name]]
                m.labels["time"] = [m.time]
                m.units["time"] = "ms" if scale == 1e-3 else "s"
                break
    if "seq" in names and extras:
        m.cols.append(Column(names["seq"], "seq", "seq"))
    if not any(k.startswith("a") for k in overrides):
        m.accel = _units(m, names, "a", ACCEL_UNITS, "accel", False)
    if not any(k.startswith("g") for k in overrides):
        m.gyro = _units(m, names, "g", GYRO_UNITS, "gyro", True)
    groups = _groups(header)
    for what, short in (("time", "t"), ("accel", "a"), ("gyro", "g")):
        keys = ["t"] if what == "time" else [f"{short}{a}" for a in AXES]
        given = [(k, overrides[k]) for k in keys if k in overrides]
        if given:
            picks = []
            for k, v in given:
                i = _find(header, v)
                picks.append((i, 0 if what == "time" else AXES.index(k[1]), header[i]))
            if len(given) < len(keys):  # (the unit is told from all three axes)
                have = [k for k, _ in given]
                missing = [k for k in keys if k not in have]
                raise ValueError(
                    f"--columns: {', '.join(missing)} missing ({', '.join(have)} given): "
                    f"name all three, {'=NAME,'.join(keys)}=NAME"
                )
            stated = {_stated(what, n) for _, _, n in picks}
            unit = stated.pop() if len(stated) == 1 else None
        elif what in m.units:
            continue  # a recording's own name
        elif what in groups:
            found = groups[what]
            picks = [(i, a, n) for i, a, n, _ in found]
            unit = found[0][3]
        else:
            continue
        _add(m, what, sorted(picks, key=lambda p: p[1]), unit)
    if overrides:
        _check_distinct(m.cols, header)
    m.cols.sort(key=lambda c: _ORDER.get(c.kind, len(_ORDER)))
    for what, unit in units.items():  # the options override what the header says
        if what in m.labels:
            m.set_unit(what, unit)
    # raw counts alongside SI columns are returned too (not converted)
    for p, kind, unit in (("a", "accel", m.accel), ("g", "gyro", m.gyro)):
        if unit != "raw" and extras:
            for a in AXES:
                n = f"{p}{a}_raw"
                if n in names:
                    m.cols.append(Column(names[n], n, f"{kind}_raw_extra", AXES.index(a)))
                    m.raw = True
    for prefix, unit, kind in (("v", "true_mps", "vtrue"), ("a", "true_mps2", "atrue")):
        for a in AXES:
            n = f"{prefix}{a}_{unit}"
            if n in names:
                m.cols.append(Column(names[n], n, kind, AXES.index(a)))
                m.truth = True
    return m
