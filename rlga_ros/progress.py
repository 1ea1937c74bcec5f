"""One progress line for long runs: a bar when stderr is a terminal, periodic lines otherwise (CI, logs)."""

from __future__ import annotations

import sys
import time


class ProgressLine:
    def __init__(self, total: float, unit: str = "min", stream=None, every_s: float = 2.0):
        self.total, self.unit = total, unit
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.every_s = every_s if not self.tty else 0.1
        self._last = 0.0
        self._t0 = time.perf_counter()

    def due(self) -> bool:
        """An :meth:`update` now would write (callers skip building the text otherwise)."""
        return time.perf_counter() - self._last >= self.every_s

    def update(self, done: float, text: str, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last < self.every_s:
            return
        self._last = now
        frac = min(1.0, done / self.total) if self.total else 0.0
        bar = "#" * int(frac * 24)
        line = f"[{bar:<24}] {done:7.1f}/{self.total:g} {self.unit} | {text} | {now - self._t0:5.1f}s"
        if self.tty:
            self.stream.write("\r" + line[:160].ljust(160))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self, text: str = "") -> None:
        if self.tty:
            self.stream.write("\n")
        if text:
            self.stream.write(text + "\n")
        self.stream.flush()


def describe(session) -> str:
    """The learner's counters in a few words (shared by the CLI and the learner node's status)."""
    st = session.learner.stats
    last = session.checks[-1] if session.checks else None
    check = f"last check {last.proper_steps}/{session.p.steps} proper" if last else "no check yet"
    need = getattr(session.check, "certificate_runs", None)
    if last and need and session.p.rule == "attempts":  # successful attempts before the check stopped
        check = (
            f"last check {last.runs_passed}/{session.p.attempts} attempts succeeded, {need} needed "
            f"(best {max(c.runs_passed for c in session.checks)})"
        )
    if last and need and session.p.rule == "certified":  # how far the certificate got (a screen = run 1)
        check += f", {last.runs_passed}/{need} runs (best {max(c.runs_passed for c in session.checks)})"
    parts = [f"phase {st.phase}", f"negatives {st.negatives}"]
    if session.learner.algo == "rlga":
        parts += [
            f"local problems {st.local_problems}",
            f"generations {st.generations}",
            f"population {st.population}",
            f"locked {st.locked_states}",
            f"active {st.active_states}",
        ]
    parts.append(check)
    return ", ".join(parts)
