"""The old path of :mod:`limbtrack.body.lab`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.body.lab import lab_axes
