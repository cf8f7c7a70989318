"""mjnav: decentralized safe navigation of differential-drive robots (MA-CLF-QP) in MuJoCo."""

import os

# Off-screen rendering must pick its GL backend before mujoco is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
