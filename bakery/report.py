"""The report of one bake: settings used, error figures, counts, timings, warnings.

A report is what the CLI prints on stderr after a bake and what ``--report``
writes as JSON. Settings include the defaults that were applied, so a user
sees which border rule or filter actually ran. ``timings`` holds disjoint stages (each
second counted once); ``wall_seconds`` is the whole bake, from the report's creation to
its first rendering or JSON, so the summary's total is the run's and the stages'
remainder shows as ``other``. A command's report also counts its ``start-up`` (from the
command's start to the report's creation: :meth:`Report.add_start_up`), so its total is the
whole command as a user runs it.
"""

from __future__ import annotations

import json
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field


@dataclass
class Report:
    command: str
    inputs: list[str] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    settings: dict = field(default_factory=dict)
    figures: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    #: per mip level of a texture file: its size, the error of its stored blocks, encode time
    levels: list[dict] = field(default_factory=list)
    #: wall time of the whole bake (seconds), set by :meth:`finish`
    wall_seconds: float | None = None

    def __post_init__(self) -> None:
        self._started = time.perf_counter()

    def add_start_up(self) -> None:
        """Count the command's start-up (interpreter, imports, the client's hand-over to the
        resident worker: from the command's start to this report's creation) as the stage
        ``start-up``, so ``wall_seconds`` is the whole command. Before :meth:`finish`."""
        from bakery.clock import seconds_since_command_started

        since = seconds_since_command_started()
        if since is None or self.wall_seconds is not None or "start-up" in self.timings:
            return
        start_up = max(0.0, since - (time.perf_counter() - self._started))
        self.timings = {"start-up": start_up, **self.timings}
        self._started -= start_up

    @classmethod
    def of(cls, command: str, params) -> Report:
        """A report of ``command`` whose settings start as every parameter of the op
        (``params``, its :class:`~bakery.registry.spec.OpParams`): what the bake was asked,
        next to what it resolved (a depth, an encoder) as it adds them."""
        return cls(command, settings=params.values())

    def finish(self) -> float:
        """Fix ``wall_seconds`` (the first call: the time since the report was made) and
        return it; never less than the sum of the stages."""
        if self.wall_seconds is None:
            self.wall_seconds = time.perf_counter() - self._started
        return max(self.wall_seconds, sum(self.timings.values()))

    @contextmanager
    def timed(self, stage: str):
        """Add the wall time of the block to ``timings[stage]`` (seconds)."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.timings[stage] = self.timings.get(stage, 0.0) + time.perf_counter() - start

    def add_write(self, write_report) -> None:
        self.outputs.append(write_report.path)
        if getattr(write_report, "encoder", ""):
            self.settings.setdefault("encoder", write_report.encoder)
        if write_report.clamped:
            self.counts["clamped_on_write"] = (self.counts.get("clamped_on_write", 0)
                                               + write_report.clamped)
        self.warnings.extend(f"{write_report.path}: {w}" for w in write_report.warnings)

    def to_dict(self) -> dict:
        self.finish()
        return asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    def render(self) -> str:
        """A short human summary (for stderr)."""
        lines = [f"{self.command}: wrote {', '.join(self.outputs) or 'nothing'}"]
        if self.settings:
            lines.append("  settings: " + ", ".join(f"{k}={_fmt(v)}" for k, v in self.settings.items()
                                                     if v is not None))
        if self.figures:
            lines.append("  figures:  " + ", ".join(f"{k}={_fmt(v)}" for k, v in self.figures.items()))
        if self.counts:
            lines.append("  counts:   " + ", ".join(f"{k}={v}" for k, v in self.counts.items()))
        total = self.finish()
        if self.timings:
            parts = [f"{k} {v:.3f}s" for k, v in self.timings.items()]
            other = total - sum(self.timings.values())
            if other >= 0.0005:
                parts.append(f"other {other:.3f}s")
            lines.append(f"  time:     {total:.3f}s ({', '.join(parts)})")
        if self.levels:
            lines.append("  levels:   " + "; ".join(
                f"{lv['level']}: {lv['size']} " + " ".join(
                    f"{k}={_fmt(v)}" for k, v in lv.items() if k not in ("level", "size"))
                for lv in self.levels))
        lines.extend(f"  warning:  {w}" for w in self.warnings)
        return "\n".join(lines)


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)
