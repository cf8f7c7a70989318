"""MA-CLF-QP (Khan, Baranwal, Sukumar, AAMAS 2024) with a braking-aware safety filter and one liveness
rule: the redesign of issue 21, registered as `ma-clf-qp-next` until it holds `ma-clf-qp`'s results.

settings.py   declared parameters -> one typed `Settings` with every derived quantity
filter.py     the safety rows (robots, movers, obstacles) and the braking input they always admit
aim.py        where the CLF aims: the route planner, then the give-way rule, in one declared order
solvers.py    the QP, exactly (batched) or with OSQP (the reference)
decider.py    aim -> rows -> solve -> command for a group of robots
controller.py the registered controller
"""

from mjnav.controllers.ma_clf_qp_next.controller import MaClfQpNext
from mjnav.controllers.ma_clf_qp_next.settings import PARAMS

__all__ = ["PARAMS", "MaClfQpNext"]
