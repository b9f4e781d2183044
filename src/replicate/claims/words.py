"""The wording rules every claim shares: where an interval lies (:func:`side`), how sides become
a clause (:func:`sides_phrase`), lists, percentages, and the README markers of a claim block."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

__all__ = [
    "FEET",
    "GRIP_NAMES",
    "MEASURE_WORDS",
    "PLANNER_WORDS",
    "capital",
    "claims_markers",
    "defined",
    "feet_phrase",
    "join",
    "pct",
    "range_pct",
    "render_safely",
    "side",
    "sides_phrase",
]


FEET = ("ball", "flat", "soft")


#: The grip bench's grips (:mod:`replicate.contact`) as findings and tables name them.
GRIP_NAMES = {"slide_ratio": "slide ratio", "tip_moment_nm": "tip moment"}


PLANNER_WORDS = {"cnn": "the CNN", "oracle": "the exact oracle", "baseline": "the baseline"}


MEASURE_WORDS = {
    "max_abs_roll_deg": "max |roll| over the whole run",
    "max_abs_pitch_deg": "max |pitch| over the whole run",
    "max_abs_roll_deg_1m": "max |roll| over the first metre",
    "max_abs_pitch_deg_1m": "max |pitch| over the first metre",
}


def capital(text: str) -> str:
    return text[:1].upper() + text[1:]


def side(low: float, high: float) -> str:
    """Where a 95 % interval lies: ``"below"`` zero, ``"above"`` zero, or ``"zero"`` (it holds
    zero, or is undefined: NaN, or None as JSON writes NaN)."""
    if low is None or high is None:
        return "zero"
    if high < 0:
        return "below"
    if low > 0:
        return "above"
    return "zero"


def join(items: Iterable[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    items = list(items)
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def feet_phrase(feet: Sequence[str]) -> str:
    return "every foot" if tuple(feet) == FEET else f"{join(feet)} feet"


def sides_phrase(
    sides: Mapping[str, str],
    words: Mapping[str, str],
    describe: Callable[[Sequence[str]], str] = feet_phrase,
) -> str:
    """One clause per side that occurs, in the order below, above, zero: ``words[side]`` for the
    keys on that side (``describe`` names them), e.g. "lower for ball and soft feet (intervals
    below zero), no different for flat feet (the interval holds zero)"."""
    parts = []
    for where in ("below", "above", "zero"):
        keys = [k for k, s in sides.items() if s == where]
        if not keys:
            continue
        bracket = {
            "below": "below zero",
            "above": "above zero",
            "zero": "holding zero",
        }[where]
        many = "intervals" if len(keys) > 1 else "the interval"
        parts.append(f"{words[where]} for {describe(keys)} ({many} {bracket})")
    return "; ".join(parts)


def pct(value: float) -> str:
    return f"{100 * value:.0f} %"


def range_pct(values: Sequence[float]) -> str:
    lo, hi = min(values), max(values)
    return pct(lo) if round(100 * lo) == round(100 * hi) else f"{100 * lo:.0f}-{pct(hi)}"


def defined(low: Any, high: Any) -> bool:
    return low is not None and high is not None and low == low and high == high


def render_safely(render: Callable[[Mapping[str, Any]], str], results: Mapping[str, Any]) -> str:
    """``render(results)``, or a line naming the key the results lack (a notebook's conclusion
    cell and README's block say what did not run instead of failing)."""
    try:
        return render(results)
    except KeyError as err:
        return f"Not run: the results lack {err}.\n"
    except (TypeError, ValueError) as err:  # an undefined number where a rule needs one
        return f"Not written: the results hold an undefined number ({err}).\n"


def claims_markers(name: str, source: str) -> tuple[str, str]:
    """The README markers of claim block ``name`` generated from ``source``."""
    return (
        f"<!-- claims:{name}:begin (generated from {source}; do not edit) -->",
        f"<!-- claims:{name}:end -->",
    )
