"""Scoring estimates: joint angle errors and orientation errors against a truth
(:mod:`limbtrack.evaluation.scores`), with the time offset fitted
(:mod:`limbtrack.evaluation.alignment`), clinical joint angles
(:mod:`limbtrack.evaluation.clinical`) and the BROAD benchmark (:mod:`limbtrack.evaluation.broad`).

The names here are those the module ``limbtrack.evaluation`` offered before it became this
package.
"""

# ruff: noqa: F401, F403, F405

from limbtrack.evaluation.scores import *
from limbtrack.evaluation.scores import __all__, text_table
