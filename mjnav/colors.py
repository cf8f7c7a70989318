"""One colour per robot, distinct for any number of robots: evenly spaced samples of a colormap.

Robots next to each other in the file (often next to each other in space) get colours far apart:
sample k takes the place of k * golden ratio (mod 1) among all N samples.
"""

from __future__ import annotations

import numpy as np

COLORMAP = "turbo"
COLORMAP_RANGE = (0.05, 0.95)  # turbo's ends are near black and dark red
GOLDEN = (np.sqrt(5) - 1) / 2


def robot_colors(n: int) -> list[tuple[float, float, float]]:
    """n distinct RGB colours (0-1), the same for the robots' bodies, markers, trails and plots."""
    from matplotlib import colormaps

    rank = np.argsort(np.argsort((np.arange(n) * GOLDEN) % 1.0))
    low, high = COLORMAP_RANGE
    cmap = colormaps[COLORMAP]
    rgba = cmap(low + (high - low) * (rank + 0.5) / max(n, 1))
    return [(float(r), float(g), float(b)) for r, g, b, _ in rgba]
