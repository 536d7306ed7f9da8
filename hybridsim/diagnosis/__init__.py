"""Diagnosis of the physics a recalibrated seed model leaves out (docs/design.md, diagnosis).

Modules, in the order of the arrows: :mod:`~hybridsim.diagnosis.sensitivity` ->
:mod:`~hybridsim.diagnosis.rank`; :mod:`~hybridsim.diagnosis.noise` (an AR
noise model of a residual) -> :mod:`~hybridsim.diagnosis.locate` and
:mod:`~hybridsim.diagnosis.crossval` (K-fold and forecast cross-validation, the
CV rule) -> :mod:`~hybridsim.diagnosis.select` (acceptance rule, effective BIC,
forward and backward steps); :mod:`~hybridsim.diagnosis.report` (:class:`Diagnosis`,
:func:`write_report`); :mod:`~hybridsim.diagnosis.pipeline` (:func:`diagnose`,
which wires them).  All of them use :mod:`hybridsim.fitting`, never the reverse.
"""

from hybridsim.diagnosis.pipeline import diagnose
from hybridsim.diagnosis.report import Diagnosis, write_report

__all__ = ["Diagnosis", "diagnose", "write_report"]
