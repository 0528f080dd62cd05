"""The pieces docs/performance.md is rendered with: checked access to results.json, the figure
registry, number formats and Markdown tables.

A figure is a function of one section of ``benchmarks/results.json`` that returns Markdown
(a table, or a few words inside a sentence); :func:`figure` registers it under the name the
template's ``{{name}}`` field uses.  A section the file does not have renders as
:data:`NOT_MEASURED`; a key missing from a section it has is a :class:`ReportError` naming
the key's path, never a silent blank.
"""
from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

NOT_MEASURED = "not measured in this results.json"


class ReportError(Exception):
    """results.json lacks a key a figure needs, or the template names an unknown figure."""

    def __init__(self, path: str, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path, self.problem = path, problem


class Node:
    """A dict or list of results.json with its path: ``node["key"]`` raises :class:`ReportError`
    naming ``sections.gp.fit.rows[0].key`` when the key is missing."""

    def __init__(self, data: Any, path: str) -> None:
        self.data, self.path = data, path

    def _child_path(self, key: str | int) -> str:
        return f"{self.path}[{key}]" if isinstance(key, int) else f"{self.path}.{key}"

    def __getitem__(self, key: str | int) -> Any:
        data = self.data
        found = (isinstance(data, dict) and key in data) or (
            isinstance(data, list) and isinstance(key, int) and -len(data) <= key < len(data))
        if not found:
            raise ReportError(self._child_path(key), "missing (rerun the benchmark section that writes it)")
        value = data[key]
        return Node(value, self._child_path(key)) if isinstance(value, (dict, list)) else value

    def get(self, key: str) -> Any:
        """The value of an optional key (None when absent)."""
        if not isinstance(self.data, dict) or key not in self.data:
            return None
        return self[key]

    def __contains__(self, key: str) -> bool:
        return isinstance(self.data, dict) and key in self.data

    def __iter__(self) -> Iterator[Any]:
        if not isinstance(self.data, list):
            raise ReportError(self.path, f"expected a list, found {type(self.data).__name__}")
        return (self[i] for i in range(len(self.data)))

    def __len__(self) -> int:
        return len(self.data)

    def items(self) -> Iterator[tuple[str, Any]]:
        if not isinstance(self.data, dict):
            raise ReportError(self.path, f"expected a table, found {type(self.data).__name__}")
        return ((k, self[k]) for k in self.data)

    def number(self, key: str | int) -> float:
        """A measured number (an error when missing or not a number)."""
        v = self[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ReportError(self._child_path(key), f"expected a number, found {v!r}")
        return float(v)


@dataclass(frozen=True)
class Figure:
    """One ``{{name}}`` field: ``render(section)`` for the results.json section ``section``
    (None: the whole file); ``fallback`` renders it when that section is absent."""

    name: str
    section: str | None
    render: Callable[[Node], str]
    fallback: Callable[[], str] | None = None


FIGURES: dict[str, Figure] = {}


def figure(name: str, section: str | None = None,
           fallback: Callable[[], str] | None = None) -> Callable[[Callable[[Node], str]], Callable[[Node], str]]:
    """Register ``fn`` as the figure ``name`` of results.json section ``section``."""
    def register(fn: Callable[[Node], str]) -> Callable[[Node], str]:
        if name in FIGURES:
            raise ValueError(f"figure {name} registered twice")
        FIGURES[name] = Figure(name, section, fn, fallback)
        return fn
    return register


def not_measured(section: str) -> str:
    """What a figure of an absent section prints."""
    return f"*{NOT_MEASURED}* (`python -m benchmarks --only {section}` records it)"


def render_figure(name: str, results: Node) -> str:
    """The Markdown of figure ``name`` from the whole results.json ``results``."""
    fig = FIGURES.get(name)
    if fig is None:
        raise ReportError(f"{{{{{name}}}}}", "the template names a figure benchmarks/report_figures.py does not define")
    if fig.section is None:
        return short_exponents(fig.render(results))
    sections = results["sections"]
    if fig.section not in sections:
        return fig.fallback() if fig.fallback is not None else not_measured(fig.section)
    return short_exponents(fig.render(sections[fig.section]))


# --- formats ---------------------------------------------------------------------------------------


def short_exponents(text: str) -> str:
    """``2.27e+07`` -> ``2.27e7``, ``1.1e-08`` -> ``1.1e-8`` in a figure's text."""
    return re.sub(r"(\d)e([+-])0*(\d)", lambda m: m.group(1) + "e" + m.group(2).replace("+", "") + m.group(3), text)


def num(x: float | None, spec: str = ".3g") -> str:
    """``x`` in ``spec``; ``-`` for a value the benchmark records as not applicable (None)."""
    return "-" if x is None else short_exponents(format(x, spec))


def sig(x: float) -> str:
    """Three significant digits, without an exponent from 100 up: ``8.17``, ``26.4``, ``1003``."""
    return f"{x:.0f}" if abs(x) >= 100 else num(x)


def times(x: float | None, spec: str = ".3g") -> str:
    """A ratio: ``6.58x``."""
    return "-" if x is None else f"{num(x, spec)}x"


def count(x: float) -> str:
    """An integer with thin groups: ``406 218``."""
    return f"{round(x):,}".replace(",", " ")


def duration(seconds: float) -> str:
    """``22 us``, ``1.1 ms``, ``0.34 s`` (two to three significant digits)."""
    for scale, unit in ((1e-6, "us"), (1e-3, "ms")):
        if seconds < 1000 * scale:
            return f"{seconds / scale:.2g} {unit}" if seconds / scale < 100 else f"{seconds / scale:.0f} {unit}"
    return f"{seconds:.2g} s" if seconds < 100 else f"{seconds:.0f} s"


def table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)
