"""Which parameters a calibration may fit, their bounds, and the scaled coordinates the optimiser works in.

Any numeric parameter of ``pamarm info`` can be fitted, except the few that are not
physical quantities of a smooth free run: ``sample_period`` and ``timestep`` fix the
sampling, ``maxwell_slip_elements`` is a whole number, and ``transport_delay`` sizes the
valves' command history (a delay a step longer or shorter is a model of another size,
which ``mujoco.rollout`` cannot batch; at the profiles' delays, whole numbers of steps,
any longer one is).

The optimiser sees each parameter divided by its scale (the start value's magnitude, or
its range where the start value is 0), so every coordinate starts near 1 and the
finite-difference steps are relative.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from pamarm.profiles import Parameter

NOT_FITTED = {
    "sample_period": "it fixes the sampling of the traces",
    "timestep": "it fixes the physics step",
    "maxwell_slip_elements": "it is a whole number (the number of Maxwell-slip elements)",
    "transport_delay": "it sizes the valves' command history (a longer delay is a model of another size, "
    "which mujoco.rollout cannot batch)",
}


@dataclasses.dataclass(frozen=True)
class Fitted:
    """One fitted parameter: name, start value, bounds [SI units, the table's], and the optimiser's scale."""

    name: str
    start: float
    low: float
    high: float
    unit: str

    @property
    def scale(self) -> float:
        return abs(self.start) if self.start != 0 else self.high - self.low


def fitted_parameters(
    table: Mapping[str, Parameter],
    names: Sequence[str],
    bounds: Mapping[str, Any] | None = None,
    start: Mapping[str, Any] | None = None,
) -> list[Fitted]:
    """Check the names to fit and their bounds against the parameter table; ``ValueError`` naming the input.

    Args:
        table: the profile's parameters (values are the start values unless ``start`` gives one).
        names: parameters to fit (distinct, at least one).
        bounds: ``{name: (low, high)}`` [SI], inside the table's range; default the table's range.
        start: start values overriding the table's (e.g. the user's fixed overrides).
    """
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    names = list(names)
    if not names:
        raise ValueError("fit: name at least one parameter to fit")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"fit: {', '.join(twice)} named more than once")
    bounds = dict(bounds or {})
    extra = sorted(set(bounds) - set(names))
    if extra:
        raise ValueError(f"bounds: {', '.join(extra)} not among the fitted parameters ({', '.join(names)})")
    fitted = []
    for name in names:
        if not isinstance(name, str) or name not in table:
            raise ValueError(f"fit: unknown parameter {name!r}; valid names: {', '.join(table)}")
        p = table[name]
        if isinstance(p.value, (bool, str)):
            raise ValueError(
                f"fit: {name!r} is not numeric (it is a choice: {', '.join(map(repr, p.choices))}); only numbers are fitted"
            )
        if name in NOT_FITTED:
            raise ValueError(f"fit: {name!r} cannot be fitted: {NOT_FITTED[name]}")
        value = float((start or {}).get(name, p.value))
        low, high = float(p.low), float(p.high)
        if name in bounds:
            low, high = _bounds(name, bounds[name], p)
        if not low <= value <= high:
            value = min(max(value, low), high)  # the optimiser starts inside its box
        fitted.append(Fitted(name, value, low, high, p.unit))
    return fitted


def _bounds(name: str, pair: Any, p: Parameter) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in pair)
    except (TypeError, ValueError):
        raise ValueError(f"bounds of {name!r}: need (low, high) numbers [{p.unit}], got {pair!r}") from None
    if not (math.isfinite(low) and math.isfinite(high)) or not low < high:
        raise ValueError(f"bounds of {name!r}: need finite low < high, got {pair!r}")
    if low < p.low or high > p.high:
        raise ValueError(
            f"bounds of {name!r}: ({low:g}, {high:g}) {p.unit} reach outside the parameter's range [{p.low:g}, {p.high:g}]"
        )
    return low, high


def parse_bounds(items: Sequence[str]) -> dict[str, tuple[float, float]]:
    """``NAME=LOW:HIGH`` strings (``--bounds``) as ``{name: (low, high)}``."""
    out: dict[str, tuple[float, float]] = {}
    for item in items:
        name, sep, span = item.partition("=")
        low, colon, high = span.partition(":")
        try:
            if not (sep and colon and name.strip()):
                raise ValueError
            out[name.strip()] = (float(low), float(high))
        except ValueError:
            raise ValueError(f"--bounds takes NAME=LOW:HIGH, got {item!r}") from None
    return out
