"""Baselines on the same robots, sensors and wheel mapping as MA-CLF-QP (issue 22).

go_to_goal.py  `go-to-goal`: a proportional controller of a point ahead of the robot, no avoidance (the floor)
cbf.py         `cbf`: the Robotarium's unicycle barrier certificate around the same nominal controller
navground.py   the adapter to navground's behaviours (optional extra: pip install 'mjnav[baselines]')
orca.py, hrvo.py, social_force.py, hl.py   `orca`, `hrvo`, `social-force`, `hl`: navground's own behaviours
"""

from mjnav.controllers.baselines import cbf, go_to_goal, hl, hrvo, orca, social_force

__all__ = ["cbf", "go_to_goal", "hl", "hrvo", "orca", "social_force"]
