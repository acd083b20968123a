"""Progress for the long Python jobs: what a training stage has done so far, read from its
`train.log` (the lines `avi_ht.train` prints: `epoch E step S/N ...`, then `validation {...}` at
each epoch's end), for the pipeline's console line while stages train side by side; and a line
per finished step of a job made of steps (`StepProgress`, `models/evaluate`). Standard library
only: the tests run it without torch."""

import re
import sys
import time
from pathlib import Path

STEP = re.compile(r"^epoch (\d+) step (\d+)/(\d+) .* elapsed (\d+)s")


def stage_progress(log: Path, epochs: int):
    """(share done in [0, 1], elapsed s, estimated s left) from the newest step line of `log`, or
    None before the first one. The elapsed time is the run's own (a resumed run's included)."""
    try:
        text = Path(log).read_text(errors="replace")
    except OSError:
        return None
    for line in reversed(text.splitlines()):
        m = STEP.match(line)
        if m:
            epoch, step, steps, elapsed = (int(g) for g in m.groups())
            done = min(1.0, (epoch + step / max(steps, 1)) / max(epochs, 1))
            left = elapsed * (1 - done) / done if done > 0 else float("inf")
            return done, elapsed, left
    return None


def minutes(s: float) -> str:
    return "?" if s == float("inf") else f"{int(s // 60)}:{int(s % 60):02d}"


def status_line(stages) -> str:
    """One line for the stages training now: `name 37% (12:05, about 20:31 left)` each.
    `stages`: (name, log path, epochs)."""
    parts = []
    for name, log, epochs in stages:
        p = stage_progress(log, epochs)
        if p is None:
            parts.append(f"{name} starting")
        else:
            done, elapsed, left = p
            parts.append(f"{name} {100 * done:.0f}% ({minutes(elapsed)}, about {minutes(left)} left)")
    return "  ".join(parts)


class StepProgress:
    """A line on stderr per finished step of a long job: what it was, how long it took, the time
    so far and, when the job's last run took `expected_s`, about how long is left (from that
    run: the steps differ too much in length for a per-step estimate)."""

    def __init__(self, job: str, expected_s=None, out=None, clock=time.monotonic):
        self.job, self.expected_s, self.out, self.clock = job, expected_s, out, clock
        self.started = clock()
        self.steps = 0

    def _left(self, elapsed):
        if not self.expected_s:
            return ""
        left = self.expected_s - elapsed
        return f", about {minutes(left)} left" if left > 0 else ", longer than the last run"

    def step(self, what: str, seconds: float):
        self.steps += 1
        elapsed = self.clock() - self.started
        print(f"{self.job}: {what} done in {seconds:.1f} s (step {self.steps}; {minutes(elapsed)} in{self._left(elapsed)})",
              file=self.out or sys.stderr, flush=True)

    def note(self, what: str):
        """A step starting that may take long (a subprocess)."""
        print(f"{self.job}: {what}", file=self.out or sys.stderr, flush=True)
