"""Conformance report: what an importer did with every attribute and schema of a scene file.

One design for every importer (USD: ``warpphys.usd``; MJCF: ``warpphys.mjcf_report``): an entry
names where the item came from (a USD prim path or an MJCF element), the item (an attribute,
relationship or applied API schema; an MJCF element's tag or attribute), a ``Status`` and a
detail saying how it was converted or why it was ignored. Both loaders set ``model.report``. Nothing an
importer reads or skips goes unlisted, so a scene never loses authored physics silently;
``check_strict`` turns any IGNORED entry into a one-line SceneError.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from .errors import SceneError


class Status(enum.Enum):
    """What the importer did with one authored item."""

    HONOURED = "honoured"  # simulated as the schema defines it
    CONVERTED = "converted"  # simulated, mapped onto something the engine has (the detail says how)
    IGNORED = "ignored"  # not simulated (the detail says why)
    REFUSED = "refused"  # the loader raises SceneError for it (MJCF: tendons, equalities, ...)


_RANK = {Status.HONOURED: 0, Status.CONVERTED: 1, Status.IGNORED: 2, Status.REFUSED: 3}


@dataclass(frozen=True)
class Entry:
    source: str  # USD prim path (or MJCF element) the item is authored on
    name: str  # attribute / relationship name, or applied API schema / prim type
    status: Status
    detail: str  # how it was honoured or converted, or why it was ignored

    def line(self) -> str:
        return f"{self.status.value:9s} {self.source} {self.name}: {self.detail}"


class ConformanceReport:
    """Ordered entries, at most one per (source, name). A later verdict replaces an earlier one
    only if it is further from HONOURED (HONOURED < CONVERTED < IGNORED): an importer that reads
    an item and later changes or drops it must not report it as simulated as authored."""

    def __init__(self, file: str):
        self.file = file
        self._entries: dict = {}
        # Extra outputs importers hand back beside the model (e.g. USD drive targets by joint).
        self.joint_targets: dict = {}

    def add(self, source: str, name: str, status: Status, detail: str) -> None:
        key = (str(source), str(name))
        old = self._entries.get(key)
        if old is None or _RANK[Status(status)] > _RANK[old.status]:
            self._entries[key] = Entry(key[0], key[1], Status(status), str(detail))

    def honoured(self, source, name, detail="") -> None:
        self.add(source, name, Status.HONOURED, detail)

    def converted(self, source, name, detail) -> None:
        self.add(source, name, Status.CONVERTED, detail)

    def ignored(self, source, name, detail) -> None:
        self.add(source, name, Status.IGNORED, detail)

    def has(self, source, name) -> bool:
        return (str(source), str(name)) in self._entries

    def get(self, source, name) -> Entry | None:
        return self._entries.get((str(source), str(name)))

    @property
    def entries(self) -> list:
        return list(self._entries.values())

    def of(self, status: Status) -> list:
        return [e for e in self._entries.values() if e.status == status]

    def __iter__(self):
        return iter(self._entries.values())

    def __len__(self) -> int:
        return len(self._entries)

    def counts(self) -> dict:
        return {s: len(self.of(s)) for s in Status}

    def lines(self) -> list:
        """Text lines: a summary, then one line per entry (status, source, name: detail)."""
        c = self.counts()
        head = f"conformance report for {self.file}: {len(self)} items, " + ", ".join(
            f"{c[s]} {s.value}" for s in Status
        )
        # Grouped by prim (stable: an importer's order within a prim is kept).
        return [head] + ["  " + e.line() for e in sorted(self._entries.values(), key=lambda e: e.source)]

    def check_strict(self) -> None:
        """Raise one SceneError line if anything was ignored (``--strict``). REFUSED items are the
        loader's own errors, raised whether strict or not."""
        bad = self.of(Status.IGNORED)
        if bad:
            first = bad[0]
            more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
            raise SceneError(
                f"{self.file}: strict mode: {len(bad)} authored item(s) ignored; first: "
                f"{first.source} {first.name}: {first.detail}{more}"
            )
