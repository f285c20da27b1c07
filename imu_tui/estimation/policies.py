"""Fading policies and innovation-covariance (C0) estimators, as frozen values.

A fading policy decides the factor λk ≥ 1 in ``P⁻ = λk Φ P Φᵀ + G Q Gᵀ`` (7):

- ``kf``    λ = 1 (the plain Kalman filter),
- ``ffkf``  λ = c, a constant ≥ 1 (fixed fading memory; FilterPy ``alpha`` = √c),
- ``afkf1`` λ = max(1, trace(N M⁻¹) / m)   (Xia et al. 1994, algorithm 1, eq. 15),
- ``afkf2`` λ = max(1, trace(N) / trace(M)) (Xia et al. 1994, algorithm 2, eq. 18),

then clipped to ``lambda_max``. The adaptive policies need C0, an estimate of the
innovation covariance E[z zᵀ], given by one of the estimators (``c0``):

- ``thesis``     D1 = D1/λ(k−1) + z zᵀ, D2 = D2/λ(k−1) + 1, C0 = D1/D2   (11)–(14)
- ``forget:b``   D1 = b D1 + z zᵀ,      D2 = b D2 + 1     (0 < b < 1, memory ≈ 1/(1−b))
- ``hybrid:b``   as ``thesis`` but dividing by max(λ(k−1), 1/b)      (0 < b < 1)
- ``window:N``   the mean of z zᵀ over the last N innovations         (N ≥ 1)

The integer codes below are what the compiled per-sample loops dispatch on.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field

POLICIES: tuple[str, ...] = ("kf", "ffkf", "afkf1", "afkf2")
POLICY_KF, POLICY_FFKF, POLICY_AFKF1, POLICY_AFKF2 = 0, 1, 2, 3
POLICY_CODES: dict[str, int] = {name: code for code, name in enumerate(POLICIES)}

C0_KINDS: tuple[str, ...] = ("thesis", "forget", "hybrid", "window")
C0_THESIS, C0_FORGET, C0_HYBRID, C0_WINDOW = 0, 1, 2, 3
C0_CODES: dict[str, int] = {name: code for code, name in enumerate(C0_KINDS)}

#: trace(M) guard: when trace(M) ≤ M_EPS · trace(R) the adaptive policies hold the
#: previous λ(k−1) (M carries no information about the model error then; the
#: ratio N/M would only amplify rounding noise). Relative to R so it has units.
M_EPS: float = 1e-12


@dataclass(frozen=True)
class C0Spec:
    """A parsed innovation-covariance estimator: ``kind`` and its parameter.

    ``b`` is the forgetting factor (forget/hybrid, 0 < b < 1, else 1.0);
    ``window`` the window length in steps (window, else 1).
    """

    kind: str = "thesis"
    b: float = 1.0
    window: int = 1

    @property
    def code(self) -> int:
        """Integer code used by the per-sample loops."""
        return C0_CODES[self.kind]

    @classmethod
    def parse(cls, text: str) -> C0Spec:
        """Parse ``thesis`` | ``forget:B`` | ``hybrid:B`` | ``window:N``.

        Raises ``ValueError`` naming ``c0`` and the rule that was broken.
        """
        spec = str(text).strip().lower()
        kind, _, arg = spec.partition(":")
        if kind == "thesis":
            if arg:
                raise ValueError(f"c0: 'thesis' takes no parameter, got {text!r}")
            return cls("thesis")
        if kind in ("forget", "hybrid"):
            try:
                b = float(arg)
            except ValueError:
                raise ValueError(f"c0: {kind}:B needs a number 0 < B < 1, got {text!r}") from None
            if not (0.0 < b < 1.0):
                raise ValueError(f"c0: {kind}:B needs 0 < B < 1, got {text!r}")
            return cls(kind, b=b)
        if kind == "window":
            try:
                n = int(arg)
            except ValueError:
                raise ValueError(f"c0: window:N needs an integer N >= 1, got {text!r}") from None
            if n < 1:
                raise ValueError(f"c0: window:N needs N >= 1, got {text!r}")
            return cls("window", window=n)
        raise ValueError(
            f"c0: unknown estimator {text!r} (choose thesis, forget:B, hybrid:B or window:N)"
        )

    def __str__(self) -> str:
        if self.kind in ("forget", "hybrid"):
            return f"{self.kind}:{self.b:g}"
        if self.kind == "window":
            return f"window:{self.window}"
        return self.kind


@dataclass(frozen=True)
class FilterConfig:
    """One filter of a bank: its fading policy and the policy's settings.

    Attributes:
        policy: ``kf`` | ``ffkf`` | ``afkf1`` | ``afkf2``.
        fading: the constant c ≥ 1 of ``ffkf`` (dimensionless; FilterPy alpha = √c).
        lambda_max: cap on λ, ≥ 1.
        c0: innovation-covariance estimator, ``thesis`` | ``forget:B`` | ``hybrid:B``
            | ``window:N`` (used by ``afkf1``/``afkf2``).
        warmup: number of first measurement steps with λ = 1 for the adaptive
            policies (C0 is still updated during the warm-up); integer ≥ 0.
        beta: softening β ≥ 1 in ``N = C0 − H G Q Gᵀ Hᵀ − β R`` (β = 1 in the thesis).
        name: optional label; defaults to the policy name.
    """

    policy: str = "kf"
    fading: float = 1.02
    lambda_max: float = 1e6
    c0: str = "thesis"
    warmup: int = 0
    beta: float = 1.0
    name: str | None = None
    c0_spec: C0Spec = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for key in ("fading", "lambda_max", "beta"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"{key}: must be a number, got {value!r}")
            object.__setattr__(self, key, float(value))
        if self.policy not in POLICY_CODES:
            raise ValueError(
                f"policy: unknown filter {self.policy!r} (choose from {', '.join(POLICIES)})"
            )
        if not (math.isfinite(self.fading) and self.fading >= 1.0):
            raise ValueError(
                f"fading: the constant fading factor c must be >= 1, got {self.fading}"
            )
        if not (self.lambda_max >= 1.0):  # NaN fails too; +inf means "no cap"
            raise ValueError(f"lambda_max: the cap on lambda must be >= 1, got {self.lambda_max}")
        if isinstance(self.warmup, bool) or int(self.warmup) != self.warmup or self.warmup < 0:
            raise ValueError(f"warmup: must be an integer >= 0 steps, got {self.warmup}")
        if not (math.isfinite(self.beta) and self.beta >= 1.0):
            raise ValueError(f"beta: the softening factor must be >= 1, got {self.beta}")
        object.__setattr__(self, "warmup", int(self.warmup))
        object.__setattr__(self, "c0_spec", C0Spec.parse(self.c0))

    @property
    def label(self) -> str:
        """The key of this filter's output (``name`` or the policy name)."""
        return self.name if self.name else self.policy

    @property
    def policy_code(self) -> int:
        """Integer code used by the per-sample loops."""
        return POLICY_CODES[self.policy]

    @property
    def adaptive(self) -> bool:
        """True for the policies that compute λ from the innovations."""
        return self.policy in ("afkf1", "afkf2")

    @property
    def fades(self) -> bool:
        """True when λ can exceed 1 (needs an observable model)."""
        return self.policy != "kf" and (self.policy != "ffkf" or self.fading > 1.0)

    @classmethod
    def parse_list(
        cls,
        text: str,
        *,
        fading: float = 1.02,
        lambda_max: float = 1e6,
        c0: str = "thesis",
        warmup: int = 0,
        beta: float = 1.0,
    ) -> tuple[FilterConfig, ...]:
        """Parse a comma-separated list such as ``"kf,afkf1"`` into configs.

        Raises ``ValueError`` naming an unknown or repeated filter.
        """
        names = [part.strip().lower() for part in str(text).split(",") if part.strip()]
        if not names:
            raise ValueError(f"filter: no filter given in {text!r} (choose from kf, ffkf, ...)")
        seen: set[str] = set()
        out: list[FilterConfig] = []
        for name in names:
            if name not in POLICY_CODES:
                raise ValueError(
                    f"filter: unknown filter {name!r} (choose from {', '.join(POLICIES)})"
                )
            if name in seen:
                raise ValueError(f"filter: {name!r} is listed twice")
            seen.add(name)
            out.append(
                cls(
                    policy=name,
                    fading=fading,
                    lambda_max=lambda_max,
                    c0=c0,
                    warmup=warmup,
                    beta=beta,
                )
            )
        return tuple(out)


def unique_labels(filters: Sequence[FilterConfig]) -> None:
    """Raise ``ValueError`` if two filters share a label."""
    labels = [f.label for f in filters]
    for label in labels:
        if labels.count(label) > 1:
            raise ValueError(f"filters: two filters share the label {label!r}; set name=")
