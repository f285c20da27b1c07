"""Filter panel: which filters run, model, model error, q, r, c, λ cap, axis, window;
with the ``zupt`` model, the stillness indicator and the bias estimates; with
``ins``, the stance indicator, each filter's roll/pitch/yaw and the position."""

from __future__ import annotations

from argparse import ArgumentTypeError
from typing import Any

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, VerticalScroll
from textual.widgets import Button, Checkbox, Input, Label, Select, Static

from imu_tui.cli import format_variances, variances
from imu_tui.tui.engine import FILTERS, MODEL_ERROR_LABELS, MODELS, FilterSettings
from imu_tui.tui.insview import InsView
from imu_tui.tui.widgets.tick import Tick
from imu_tui.tui.zuptview import ZuptView

WINDOWS_S = (10, 30, 120)


class FilterPanel(VerticalScroll):
    """Edits a FilterSettings; the app rebuilds the pipeline on each change."""

    def __init__(
        self,
        settings: FilterSettings,
        axes: tuple[str, ...],
        custom_error: str | None = None,
        **kw: Any,
    ):
        super().__init__(**kw)
        self._custom_error = custom_error
        self._settings = settings
        self._axes = axes

    def compose(self) -> ComposeResult:
        s = self._settings
        for pair in (FILTERS[:2], FILTERS[2:]):
            with Horizontal(classes="row filters"):
                for f in pair:
                    yield Tick(f, f in s.filters, id=f"use-{f}", compact=True)
        with Horizontal(classes="row"):
            yield Label("model", classes="key")
            yield Select(
                [(m, m) for m in MODELS], value=s.model, id="model", compact=True, allow_blank=False
            )
        info = Static("", id="zupt-info")
        info.display = s.model == "zupt"
        yield info
        nav = Static("", id="ins-info")
        nav.display = s.model == "ins"
        yield nav
        with Horizontal(classes="row"):
            yield Label("error", classes="key")
            options = [(v, k) for k, v in MODEL_ERROR_LABELS.items()]
            if s.error == "custom":  # the command line's own --model-error
                options.append((f"custom: {self._custom_error}", "custom"))
            yield Select(
                options,
                value=s.error,
                id="model-error",
                compact=True,
                allow_blank=False,
            )
        for key, label, value in (
            ("q", "q", s.q),
            ("r", "r", s.r),
            ("fading", "c", s.fading),
            ("lambda-max", "λcap", s.lambda_max),
        ):
            with Horizontal(classes="row"):
                yield Label(label, classes="key")
                yield Input(format_variances(value), id=f"set-{key}", compact=True)
        with Horizontal(classes="row"):
            yield Label("axis", classes="key")
            yield Select(
                [(a, a) for a in self._axes],
                value=s.axis,
                id="axis",
                compact=True,
                allow_blank=False,
            )
        with Horizontal(classes="row"):
            yield Label("window", classes="key")
            yield Select(
                [(f"{w} s", w) for w in WINDOWS_S],
                value=10,
                id="window",
                compact=True,
                allow_blank=False,
            )
        yield Button("Reset velocities (z)", id="reset", compact=True)

    def read(self, current: FilterSettings) -> FilterSettings:
        """The settings as the widgets show them; ValueError names a bad field."""
        filters = tuple(f for f in FILTERS if self.query_one(f"#use-{f}", Checkbox).value)
        if not filters:
            raise ValueError("choose at least one filter")
        values = {}
        for key, attr in (
            ("q", "q"),
            ("r", "r"),
            ("fading", "fading"),
            ("lambda-max", "lambda_max"),
        ):
            text = self.query_one(f"#set-{key}", Input).value
            if attr in ("q", "r"):  # one value, or one per filtered axis
                try:
                    values[attr] = variances(text)
                except ArgumentTypeError:
                    raise ValueError(f"{attr}: a number or one per axis, got {text!r}") from None
                continue
            try:
                values[attr] = float(text)
            except ValueError:
                raise ValueError(f"{attr} must be a number, got {text!r}") from None
        return FilterSettings(
            filters=filters,
            model=str(self.query_one("#model", Select).value),
            error=str(self.query_one("#model-error", Select).value),
            axis=str(self.query_one("#axis", Select).value),
            **values,
        )

    def show(self, s: FilterSettings, axes: tuple[str, ...] | None = None) -> None:
        """Show settings changed from elsewhere (keys, command palette); ``axes``: the
        running pipeline's (the axis choice follows them: ins offers x, y, z)."""
        with self.prevent(Checkbox.Changed, Select.Changed):
            for f in FILTERS:
                self.query_one(f"#use-{f}", Checkbox).value = f in s.filters
            self.query_one("#model", Select).value = s.model
            self.query_one("#model-error", Select).value = s.error
            axis = self.query_one("#axis", Select)
            if axes is not None and tuple(axes) != self._axes:
                self._axes = tuple(axes)
                axis.set_options([(a, a) for a in self._axes])
            axis.value = s.axis
        self.query_one("#zupt-info", Static).display = s.model == "zupt"
        self.query_one("#ins-info", Static).display = s.model == "ins"

    @property
    def axes(self) -> tuple[str, ...]:
        """The axes the axis choice offers."""
        return self._axes

    def show_zupt(self, view: ZuptView | None) -> None:
        """The zupt indicator (None hides it: the model is not zupt)."""
        self._show_info("#zupt-info", view)

    def show_ins(self, view: InsView | None) -> None:
        """The ins readout (None hides it: the model is not ins)."""
        self._show_info("#ins-info", view)

    def _show_info(self, selector: str, view: ZuptView | InsView | None) -> None:
        info = self.query_one(selector, Static)
        info.display = view is not None
        if view is not None:
            info.update(Text(view.lines(), no_wrap=True, overflow="ellipsis"), layout=False)

    @property
    def window_s(self) -> float:
        return float(self.query_one("#window", Select).value)  # type: ignore[arg-type]
