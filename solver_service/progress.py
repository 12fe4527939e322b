"""Progress of a long run on a terminal: a tqdm bar on a TTY, one plain line per beat otherwise.

Fed from the solver's own progress events: the ``progress`` callback of
:func:`solver_service.simulate.run_simulation`, or the ``progress`` of a service job's status
(the last such event of the job). Nothing here polls the solver; the callers hand events in as
they come. A beat event carries ``beat`` (1-based), ``t`` and ``cycle_time`` (s), ``phase``,
``newton_iteration``, ``accepted`` and ``cavities`` ({chamber: {p_mmHg, V_mL}}); a static
(load-ramp) event ``step``, ``load_fraction``, ``newton_iteration`` and ``residual``.

On a TTY the bar counts simulated milliseconds (a beat) or per-mille of the load (a ramp), so
tqdm's ETA is the remaining simulated time at the rate so far. In a log (no TTY) a beat run
writes a line when its time loop starts and one when each beat ends (wall time, ETA, the
cavities' p and V), a ramp nothing until :meth:`RunProgress.close`, which writes the outcome
line in both cases.
"""

from __future__ import annotations

import math
import shutil
import sys
import time
from dataclasses import dataclass, field
from typing import Any, TextIO


def _cavities(event: dict[str, Any]) -> str:
    parts = []
    for name, c in (event.get("cavities") or {}).items():
        if not isinstance(c, dict) or not isinstance(c.get("p_mmHg"), (int, float)):
            continue
        v = f" {c['V_mL']:.1f} mL" if isinstance(c.get("V_mL"), (int, float)) else ""
        parts.append(f"{name.upper()} {c['p_mmHg']:.0f} mmHg{v}")
    return ", ".join(parts)


def _clock(seconds: float) -> str:
    seconds = max(0, round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


def _utf8(stream: TextIO) -> bool:
    return "utf" in str(getattr(stream, "encoding", "") or "").lower()


@dataclass
class RunProgress:
    """One run's progress display.

    Parameters
    ----------
    beats : int
        Beats of a beat run; 0 for a static load ramp.
    cycle_s : float
        Cycle length of a beat run (s); ignored for a ramp.
    label : str
        What runs (``healthy``, a job id, ...), the bar's and lines' prefix.
    stream : text stream
        Where the bar or the lines go (stderr by default, so stdout stays for results).
    tty : bool or None
        Bar (True) or lines (False); None asks ``stream.isatty()``.
    position : int
        Line of the bar when several show at once (tqdm's ``position``).
    """

    beats: int = 0
    cycle_s: float = 0.0
    label: str = ""
    stream: TextIO = field(default_factory=lambda: sys.stderr)
    tty: bool | None = None
    position: int = 0
    _bar: Any = None
    _done: int = 0
    _beats_done: int = 0
    _t: float = 0.0
    _started: bool = False
    _first: tuple[float, float] | None = None  # (wall clock, simulated progress) of the first event
    _start: float = field(default_factory=time.monotonic)
    _last: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.tty is None:
            isatty = getattr(self.stream, "isatty", None)
            self.tty = bool(isatty and isatty())
        if self.tty:
            try:
                from tqdm import tqdm
            except ImportError:  # e.g. Blender's own Python running tools/headless.py: lines
                self.tty = False
                return
            beat = self.beats > 0
            size = shutil.get_terminal_size((100, 24))
            self._bar = tqdm(
                total=round(1000 * self.beats * self.cycle_s) if beat else 1000,
                file=self.stream,
                unit="ms" if beat else "‰",
                desc=self._prefix() + ("beat" if beat else "load"),
                ascii=not _utf8(self.stream),
                # the terminal's size, or COLUMNS/LINES, or 100 x 24: a pseudo-terminal without a
                # size (e.g. under `script`) reports 0 x 0, where tqdm would draw nothing
                ncols=size.columns,
                nrows=size.lines,
                position=self.position,
                bar_format="{desc}{percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} {unit} "
                "[{elapsed}<{remaining}{postfix}]",
            )

    @property
    def total_s(self) -> float:
        """Simulated time of the whole beat run (s)."""
        return self.beats * self.cycle_s

    def _prefix(self) -> str:
        return f"{self.label} " if self.label else ""

    def eta_s(self) -> float | None:
        """Wall seconds left at the rate so far (simulated time per wall second since the first
        event: a beat's pre-run and inflation do not count); None before a rate is known."""
        if self._first is None:
            return None
        wall0, done0 = self._first
        elapsed = time.monotonic() - wall0
        if self.beats > 0:
            done, total = self._t, self.total_s
        else:
            done, total = self._done / 1000.0, 1.0
        if done <= done0 or elapsed <= 0:
            return None
        return max(0.0, elapsed * (total - done) / (done - done0))

    def update(self, event: dict[str, Any] | None) -> None:
        """Show one progress event (a beat's or a ramp's, see the module docstring)."""
        if not event:
            return
        self._last = dict(event)
        if self.beats > 0 and "beat" in event:
            self._beat_event(event)
        elif isinstance(event.get("load_fraction"), (int, float)):
            self._ramp_event(event)

    def _beat_event(self, event: dict[str, Any]) -> None:
        t = event.get("t")
        if isinstance(t, (int, float)):  # the step being solved (a job's status samples few events)
            self._t = max(self._t, float(t))
            if self._first is None:
                self._first = (time.monotonic(), self._t)
        beat = int(event["beat"])
        if not self._started:
            self._started = True
            self._line(f"beat {beat}/{self.beats} started at t {self._t:.3f} s", event)
        if self._bar is not None:
            now = round(1000 * self._t)
            if now > self._done:
                self._bar.update(now - self._done)
                self._done = now
            self._bar.set_description(f"{self._prefix()}beat {beat}/{self.beats}", refresh=False)
            post = []
            if isinstance(event.get("cycle_time"), (int, float)):
                c = float(event["cycle_time"])
                if c < 1e-9 and self._t > 0:  # the end of a beat, not the start of the next
                    c = self.cycle_s
                post.append(f"t={1000 * c:.0f} ms")
            if event.get("phase"):
                post.append(str(event["phase"]))
            if isinstance(event.get("newton_iteration"), int):
                post.append(f"Newton {event['newton_iteration']}")
            cav = _cavities(event)
            self._bar.set_postfix_str(", ".join(post) + (f", {cav}" if cav else ""))
        # a beat has ended once a later beat reports, or its accepted time reaches the beat's end
        ended = beat - 1
        if event.get("accepted") and self.cycle_s > 0:
            ended = max(ended, math.floor(self._t / self.cycle_s + 1e-9))
        for k in range(self._beats_done + 1, min(ended, self.beats) + 1):
            self._line(f"beat {k}/{self.beats} done at t {k * self.cycle_s:.3f} s", event)
        self._beats_done = max(self._beats_done, min(ended, self.beats))

    def _ramp_event(self, event: dict[str, Any]) -> None:
        if event.get("newton_iteration", 0) == 0 or event.get("residual") == 0:
            now = round(1000 * float(event["load_fraction"]))
            if self._bar is not None and now > self._done:
                self._bar.update(now - self._done)
            self._done = max(self._done, now)
            if self._first is None:
                self._first = (time.monotonic(), self._done / 1000.0)
        if self._bar is not None:
            self._bar.set_postfix_str(
                f"step {event.get('step', '?')} λ={float(event['load_fraction']):.3f} "
                f"Newton {event.get('newton_iteration', '?')}"
            )

    def note(self, text: str) -> None:
        """A state change to show (``resuming``, ``reconnecting``, ``cancel requested``)."""
        if self._bar is not None:
            self._bar.set_postfix_str(text)
        else:
            print(f"{self._prefix()}{text}", file=self.stream, flush=True)

    def _line(self, head: str, event: dict[str, Any]) -> None:
        if self._bar is not None:
            return
        eta = self.eta_s()
        parts = [f"{self._prefix()}{head}", f"{_clock(time.monotonic() - self._start)} wall"]
        if eta is not None and self._t < self.total_s - 1e-9:
            parts.append(f"ETA {_clock(eta)}")
        cav = _cavities(event)
        print(", ".join(parts) + (f"; {cav}" if cav else ""), file=self.stream, flush=True)

    def close(self, outcome: str = "") -> None:
        """End the bar; write the outcome (``succeeded``, ``cancelled at t 0.412 s``, ...)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if outcome:
            where = f" at t {self._t:.3f} s" if self.beats > 0 and self._t > 0 else ""
            print(
                f"{self._prefix()}{outcome}{where} after {_clock(time.monotonic() - self._start)}",
                file=self.stream,
                flush=True,
            )
