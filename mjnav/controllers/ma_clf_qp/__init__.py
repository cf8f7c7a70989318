"""MA-CLF-QP (Khan, Baranwal, Sukumar, AAMAS 2024) with a braking-aware safety filter and one liveness
rule (the redesign of issue 21).

settings.py   declared parameters -> one typed `Settings` with every derived quantity
filter.py     the safety rows (robots, movers, obstacles) and the braking input they always admit
aim.py        where the CLF aims: the route planner, the give-way rule, sliding along obstacles, in one declared order
solvers.py    the QP, exactly (batched) or with OSQP (the reference)
decider.py    aim -> rows -> solve -> command for a group of robots
paper.py      preset="paper": the paper's MA-CLF-QP literally
controller.py the registered controller
"""

from mjnav.controllers.ma_clf_qp.controller import MaClfQp
from mjnav.controllers.ma_clf_qp.settings import PARAMS

__all__ = ["PARAMS", "MaClfQp"]
