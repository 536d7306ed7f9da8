"""Fitting: recordings, their preparation, the seed's updating procedure, the joint least-squares fit.

Modules, in the order of the arrows (each imports only those before it):
:mod:`~hybridsim.fitting.recordings` (read rig files) ->
:mod:`~hybridsim.fitting.preparation` (simulation job, start-up window, hold-out) ->
:mod:`~hybridsim.fitting.updating` (seed section 7) and
:mod:`~hybridsim.fitting.parameters` (named parameters, the optimiser's vector) ->
:mod:`~hybridsim.fitting.objective` (residual, Jacobian, valve wall) ->
:mod:`~hybridsim.fitting.scan` (scan start) and :mod:`~hybridsim.fitting.least_squares` (trf) ->
:mod:`~hybridsim.fitting.result` (FitResult and its statistics) ->
:mod:`~hybridsim.fitting.calibration` (:func:`fit_recordings`, the entry).
See docs/design.md, fitting.
"""

from hybridsim.fitting.calibration import fit_recordings
from hybridsim.fitting.parameters import Parameter, Parameters
from hybridsim.fitting.preparation import PreparedRecording, default_holdout, nrmse, prepare_all, prepare_recording
from hybridsim.fitting.result import FitResult

__all__ = ["FitResult", "Parameter", "Parameters", "PreparedRecording", "default_holdout", "fit_recordings", "nrmse",
           "prepare_all", "prepare_recording"]
