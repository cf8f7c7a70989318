"""The signals that stop a command: SIGINT (Ctrl-C), SIGTERM, SIGHUP (a closed terminal) and SIGQUIT, alike.

The first one interrupts the run: `Terminated` is raised in its loop, and the run ends as Ctrl-C ends it, its
partial result kept and written. Any later one, and any that comes once the run has closed (its result being
assembled and its outputs written), is only noted: the outputs are finished whole, then the command exits with the
first signal's status (128 + its number). SIGKILL cannot be handled; the outputs are written whole or not at all
(`mjnav.outputs.replacing`), so even it leaves no partial file under an output's name, but for the recording of
`run --out`: streamed as the run goes, it is left readable by `mjnav.load_recording` up to its last flush, and
says it is incomplete (killed in the milliseconds its end is written, other HDF5 tools need `h5clear -s` first).
A signal that comes while a flush of that recording, or its end, is written waits for the write to finish
(`mjnav.outputs.deferred_signals`).
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from typing import Any

from mjnav.outputs import SIGNALS
from mjnav.simulation import Observer, Simulation, Terminated


class Stops(Observer):
    """The handler of `SIGNALS`; as an observer of the run, it stops interrupting once the run closes."""

    def __init__(self) -> None:
        self.armed = True  # the next signal interrupts (once the run has closed it is noted only)
        self.received: int | None = None  # the first signal that came

    def handle(self, signum: int, frame: Any) -> None:
        # no output here: the signal may come in the middle of a print to the same stream
        first = self.received is None
        if first:
            self.received = signum
        if first and self.armed:
            self.armed = False
            raise Terminated(signum)

    def disarm(self) -> None:
        """From now on a signal is only noted (the outputs are being written)."""
        self.armed = False

    def on_close(self, sim: Simulation) -> None:
        self.disarm()


@contextlib.contextmanager
def handled() -> Iterator[Stops]:
    """`SIGNALS` handled by a fresh `Stops` inside the block; the previous handlers come back after it, but that
    after a signal a default handler (the process would die) comes back as ignored."""
    stops = Stops()
    previous = {signum: signal.signal(signum, stops.handle) for signum in SIGNALS}
    try:
        yield stops
    finally:
        for signum, handler in previous.items():
            # once a signal has come the command ends with its status: a later one must not end the process
            # before it returns, as the default handler would (a second SIGTERM right after the first)
            late = stops.received is not None and handler == signal.SIG_DFL
            signal.signal(signum, signal.SIG_IGN if late else handler)


def ignored() -> None:
    """`SIGNALS` ignored from now on: the command is over, and a signal during the interpreter's teardown
    (which can outlast writing the outputs) must not change the status it exits with."""
    for signum in SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
