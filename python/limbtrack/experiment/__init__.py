"""Monte Carlo experiments on simulated recordings: accuracy (the seed's Table I), consistency of
the reported uncertainty (NEES), and sweeps of one setting at a time.

Typical use::

    from limbtrack.experiment.conditions import Condition
    from limbtrack.experiment.runs import run_synthetic
    from limbtrack.experiment.tables import table_one

    result = run_synthetic(Condition(), runs=10, seed=0)
    print(table_one(result).to_markdown())

The conditions and results are in :mod:`limbtrack.experiment.conditions`, the statistics in
:mod:`limbtrack.experiment.statistics`, the runs and sweeps in :mod:`limbtrack.experiment.runs`,
the tables in :mod:`limbtrack.experiment.tables`, the figures in :mod:`limbtrack.experiment.plots`
and the simulated recordings in :mod:`limbtrack.experiment.simulation`. The names here are those
the module ``limbtrack.experiment`` offered before it became this package.
"""

# ruff: noqa: F401, F403, F405

from limbtrack.experiment import conditions, runs, statistics, tables
from limbtrack.experiment.conditions import *
from limbtrack.experiment.conditions import EM_ROUNDS, QUANTITIES
from limbtrack.experiment.runs import *
from limbtrack.experiment.statistics import *
from limbtrack.experiment.statistics import LEVEL
from limbtrack.experiment.tables import *

__all__ = [*conditions.__all__, *statistics.__all__, *runs.__all__, *tables.__all__]
