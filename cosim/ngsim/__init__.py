"""NGSIM trajectory analysis: the driver population of MODEL.md section 3 derived from real data.

Public API: :func:`analyze` (file -> outputs), :func:`load` (file -> SI frame),
:class:`AnalysisParams`, :class:`AnalysisResult`, :class:`NgsimError`; the kernels
(:func:`~cosim.ngsim.analysis.gamma_mle`, :func:`~cosim.ngsim.analysis.moving_average`, ...) live
in :mod:`cosim.ngsim.analysis`, the CLI in :mod:`cosim.ngsim.cli`.
"""

from .analysis import Analysis, AnalysisParams, gamma_mle
from .loader import NgsimError, load
from .pipeline import AnalysisResult, analyze

__all__ = [
    "Analysis", "AnalysisParams", "AnalysisResult", "NgsimError", "analyze", "gamma_mle", "load",
]
