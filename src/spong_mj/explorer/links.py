"""The explorer's view in the page's URL: what a link reopens (the map or two, the variable, the slice, the clicked
cells), read back keeping only what names the served maps' variables, axes and cells."""

from __future__ import annotations

import dataclasses
from typing import Mapping, Sequence
from urllib.parse import parse_qs, urlencode

from spong_mj.explorer.views import Map


@dataclasses.dataclass(frozen=True)
class View:
    """What the page shows: map (an index, or 'side' / 'diff' with two maps), variable, the slice's indices,
    the clicked cells' indices (each a tuple over the map's axes, oldest first)."""

    map: str = "0"
    variable: str | None = None
    picks: tuple[tuple[str, int], ...] = ()
    cells: tuple[tuple[int, ...], ...] = ()

    def query(self) -> str:
        """The URL's query string of this view ('?map=0&var=t_capture&at=m2:1&cell=6,14')."""
        items = [("map", self.map)] + ([("var", self.variable)] if self.variable else [])
        items += [("at", f"{a}:{k}") for a, k in self.picks]
        items += [("cell", ",".join(map(str, c))) for c in self.cells]
        return "?" + urlencode(items)


def view_from_query(arguments: Mapping[str, Sequence], maps: Sequence[Map], max_cells: int) -> View:
    """The view a URL asks for (Bokeh's request arguments or parse_qs of a query), keeping only what names
    the served maps' variables, axes and cells: anything else is dropped, never read as a path."""
    def text(values) -> list[str]:
        return [v.decode() if isinstance(v, bytes) else str(v) for v in values]

    modes = [str(i) for i in range(len(maps))] + (["side", "diff"] if len(maps) > 1 else [])
    which = next((v for v in text(arguments.get("map", [])) if v in modes), "0")
    first = maps[0 if which in ("side", "diff") else int(which)]
    variable = next((v for v in text(arguments.get("var", [])) if v in first.variables), None)
    picks = []
    for item in text(arguments.get("at", [])):
        axis, _, k = item.partition(":")
        if axis in first.axes and k.isdigit() and int(k) < len(first.coords(axis)):
            picks.append((axis, int(k)))
    cells = []
    for item in text(arguments.get("cell", []))[:max_cells]:
        parts = item.split(",")
        if len(parts) == len(first.axes) and all(p.isdigit() for p in parts):
            idx = tuple(int(p) for p in parts)
            if all(k < len(first.coords(a)) for a, k in zip(first.axes, idx)):
                cells.append(idx)
    return View(which, variable, tuple(picks), tuple(cells))


def parse_query(query: str) -> dict[str, list[str]]:
    return parse_qs(query.lstrip("?"))
