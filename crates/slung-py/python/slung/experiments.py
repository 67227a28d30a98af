"""The experiments of ``slung demo`` (and of the paper), each one call with its settings as
keywords; each returns a dict of its figures and ``Trace`` objects (``slung.report`` draws
any of them).

>>> import slung, slung.experiments
>>> drop = slung.experiments.slack_drop(slung.Team.open("paper3"), t_final=1.0)
>>> drop["first_all_taut"] is not None
True
"""

from ._slung import (
    experiment_lost_vehicle as lost_vehicle,
    experiment_lqr_catch as lqr_catch,
    experiment_outdoor_catch as outdoor_catch,
    experiment_plan_track as plan_track,
    experiment_rigid_carry as rigid_carry,
    experiment_rigid_catch as rigid_catch,
    experiment_slack_drop as slack_drop,
)

__all__ = [
    "lost_vehicle",
    "lqr_catch",
    "outdoor_catch",
    "plan_track",
    "rigid_carry",
    "rigid_catch",
    "slack_drop",
]
