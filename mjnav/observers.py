"""Observers of a running simulation that are not part of it: a progress bar (video is in render.py)."""

from __future__ import annotations

from tqdm import tqdm

from mjnav.simulation import Observer, Simulation, StepState


class ProgressBar(Observer):
    """A tqdm bar over simulated seconds, refreshed at most twice a second."""

    def __init__(self, leave: bool = False) -> None:
        self.leave = leave
        self.bar: tqdm | None = None

    def on_reset(self, sim: Simulation) -> None:
        self.bar = tqdm(total=round(sim.end_time, 6), unit="sim s", leave=self.leave, mininterval=0.5,
                        bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s "
                                   "[{elapsed}<{remaining}]", desc=sim.scenario.name)

    def on_step(self, sim: Simulation, state: StepState) -> None:
        if self.bar is not None:
            self.bar.update(sim.scenario.control_period)

    def on_close(self, sim: Simulation) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
