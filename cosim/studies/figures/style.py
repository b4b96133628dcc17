"""How the case figures keep every controller readable: one style per controller, axes scaled to
the traces that stay near the others, and titles wrapped into balanced lines.

* :func:`controller_styles`: a colour per controller (the registry's, the same in every run), a draw
  order with FTMPC last (on top), and line widths that shrink along that order, so a trace that
  lies exactly under another still shows as a wider band of its own colour around it; line
  styles differ as well (solid, dashed, dash-dot).
* :func:`robust_limits`: y limits that fit every trace except those that alone would stretch the
  axis by more than ``FACTOR``, or by ``DIVERGING_FACTOR`` for a controller that did not recover
  from the fault (the paper's MPC, which reaches +212 deg in case 2 while the others stay within
  0 .. -90 deg, and -405 deg in case 3 against the others' -160 .. 115); the stretched ones are reported
  as :class:`OffScale` so the figure can say where they went (:func:`note_off_scale`).
* :func:`balanced_wrap`: a title wrapped into the fewest lines that fit, of about equal length
  (no orphan word on a last line).
"""
from __future__ import annotations

import math
import re
import textwrap
from dataclasses import dataclass
from typing import Mapping, Optional, Sequence

import numpy as np

from cosim.config.controllers import REGISTRY

__all__ = ["controller_styles", "draw_order", "robust_limits", "OffScale", "note_off_scale", "balanced_wrap",
           "FACTOR", "TWIN_STYLE"]

FACTOR = 2.0
"""A trace is drawn off scale when, without it, the others (and the reference) span less than 1/FACTOR of the axis."""
DIVERGING_FACTOR = 1.25
"""A controller known not to recover is drawn off scale already when it stretches the axis by this."""
ON_TOP = tuple(name for name, c in REGISTRY.items() if c.on_top)
"""Drawn last, so they are never hidden under another trace."""
_LINESTYLES = {name: c.linestyle for name, c in REGISTRY.items() if c.linestyle is not None}
_COLORS = {name: c.color for name, c in REGISTRY.items() if c.color is not None}
_OTHER_LINESTYLES = ("-.", (0, (3, 1, 1, 1)), ":")
TWIN_STYLE = {"linestyle": (0, (1, 1.5)), "linewidth": 1.6, "alpha": 0.75}
"""A fault-free twin: dotted in its controller's colour, drawn under every run."""


def draw_order(names: Sequence[str]) -> list[str]:
    """``names`` in drawing order: as given, with the ``ON_TOP`` controllers moved last."""
    return [n for n in names if n not in ON_TOP] + [n for n in names if n in ON_TOP]


def controller_styles(names: Sequence[str]) -> dict[str, dict]:
    """{controller: matplotlib line keywords (color, linestyle, linewidth, zorder)}.

    The colour is the controller's own (the registry's: FTMPC is orange in every figure of every run,
    whatever the case lists and in which order); a controller the registry does not know takes the next
    colour no registered one has, in the order of ``names``. The width shrinks from 3.2 (drawn first,
    bottom) to 1.4 points (drawn last, top).
    """
    order = draw_order(list(names))
    n = len(order)
    styles = {}
    others = iter(_OTHER_LINESTYLES * (1 + n))
    spare = iter([c for c in (f"C{i}" for i in range(10)) if c not in _COLORS.values()] * (1 + n))
    colors = {name: _COLORS.get(name) or next(spare) for name in names}
    for rank, name in enumerate(order):
        width = 1.4 if n == 1 else 3.2 - 1.8 * rank / (n - 1)
        styles[name] = {"color": colors[name],
                        "linestyle": _LINESTYLES.get(name) or next(others),
                        "linewidth": round(width, 2), "zorder": 3 + rank,
                        "alpha": 0.7 if width > 2.5 else 1.0}
    return styles


@dataclass(frozen=True)
class OffScale:
    """A trace that left the axis: its name, the extreme value it reached and when, and when it left."""

    name: str
    extreme: float
    at: float
    left_at: float
    above: bool


def _extent(arrays) -> Optional[tuple[float, float]]:
    finite = [a[np.isfinite(a)] for a in arrays]
    finite = [a for a in finite if a.size]
    if not finite:
        return None
    return float(min(a.min() for a in finite)), float(max(a.max() for a in finite))


def robust_limits(traces: Mapping[str, tuple[np.ndarray, np.ndarray]], always: Sequence[np.ndarray] = (),
                  floor: float = 1.0, factor: float = FACTOR, pad: float = 0.08,
                  diverging: Optional[Sequence[str]] = None):
    """Y limits for ``traces`` ({name: (t, y)}) that leave out the traces that alone stretch the axis.

    ``always``: arrays that must fit (the reference); ``floor``: the smallest span that counts as
    the others' span (so a trace is not called off scale against flat lines). A trace is left out
    when the span with it exceeds ``factor`` times the span without it; the test is repeated until
    none is (at least one trace always stays). ``diverging``: when given, only these traces (the
    controllers that did not recover from the fault) may be left out, and already when they
    stretch the axis by ``DIVERGING_FACTOR``.

    Returns ``((lo, hi), [OffScale, ...])``; ``(lo, hi)`` is None when there is nothing finite.
    """
    ys = {n: np.asarray(y, dtype=float) for n, (_, y) in traces.items()}
    always = [np.asarray(a, dtype=float) for a in always]
    kept = list(ys)

    def span(names):
        ext = _extent([ys[n] for n in names] + always)
        return None if ext is None else ext

    while len(kept) > 1:
        full = span(kept)
        best, best_span = None, None
        for n in kept:
            if diverging is not None and n not in diverging:
                continue
            rest = span([k for k in kept if k != n])
            if rest is None:
                continue
            width = max(rest[1] - rest[0], floor)
            if best_span is None or width < best_span:
                best, best_span = n, width
        limit = factor if diverging is None else DIVERGING_FACTOR
        if best is None or full is None or (full[1] - full[0]) <= limit * best_span:
            break
        kept.remove(best)
    ext = span(kept)
    if ext is None:
        return None, []
    lo, hi = ext
    if hi - lo < floor:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - 0.5 * floor, mid + 0.5 * floor
    margin = pad * (hi - lo)
    lo, hi = lo - margin, hi + margin
    off = []
    for n in ys:
        if n in kept:
            continue
        t, y = (np.asarray(a, dtype=float) for a in traces[n])
        outside = np.flatnonzero(np.isfinite(y) & ((y > hi) | (y < lo)))
        if outside.size == 0:
            continue
        i = int(np.nanargmax(np.abs(y - 0.5 * (lo + hi))))
        off.append(OffScale(n, float(y[i]), float(t[i]), float(t[outside[0]]), bool(y[i] > hi)))
    return (lo, hi), off


def note_off_scale(ax, off: Sequence[OffScale], labels: Mapping[str, str], styles: Mapping[str, dict],
                   unit: str, fmt: str = "{:+.0f}", wraps: bool = False) -> None:
    """Say where each off-scale trace went: a triangle on the axis edge where it leaves, whose
    legend entry reads ``MPC off scale: +212 deg at t = 40 s`` (so no note covers a curve).

    ``wraps``: the quantity is a smallest signed angle in degrees; one that reaches +-180 is
    said to spin instead of quoting the wrapped extreme."""
    lo, hi = ax.get_ylim()
    for o in off:
        color = styles.get(o.name, {}).get("color", "k")
        name = labels.get(o.name, o.name)
        if wraps and abs(o.extreme) >= 179.0:
            text = f"{name} off scale from t = {o.left_at:.3g} s: spins (wraps at +-180 {unit})"
        else:
            text = f"{name} off scale: {fmt.format(o.extreme)} {unit} at t = {o.at:.3g} s"
        ax.plot([o.left_at], [hi if o.above else lo], marker="^" if o.above else "v", color=color, markersize=8,
                clip_on=False, zorder=10, linestyle="none", label=text)


_GLUE = re.compile(r"(\d) (s|ms|deg|m|N|rad|runs?)\b")


def balanced_wrap(text: str, width: int) -> str:
    """``text`` in the fewest lines of at most ``width`` characters, the lines of about equal length."""
    text = " ".join(text.split())
    text = _GLUE.sub("\\1\u00a0\\2", text)   # never "3" at a line's end and "s runs" on the next
    if len(text) <= width:
        return text
    lines = textwrap.wrap(text, width)
    n = len(lines)
    for w in range(math.ceil(len(text) / n), width + 1):   # the narrowest width that still needs n lines
        candidate = textwrap.wrap(text, w)
        if len(candidate) <= n:
            return "\n".join(candidate)
    return "\n".join(lines)
