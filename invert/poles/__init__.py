"""Poles of a measured effective-mass spectrum M̃(ω): ``granular-dos poles``.

From M̃(ω) of a grain-filled cup to the complex resonance frequencies (the
damped frequencies of Johnson, Hu & Makse, PRE 91, 062208 (2015), Eq. 4, in its
convention e^{-iωt}) with 1σ, the modal mass of each, and the files
``granular-dos invert`` reads. Modules: :mod:`~invert.poles.spectrum` (data and
reader), :mod:`~invert.poles.model` (the pole–residue model),
:mod:`~invert.poles.rational` (vector fitting, AAA), :mod:`~invert.poles.cleanup`
(spurious poles), :mod:`~invert.poles.order` (information criterion,
stabilisation chart), :mod:`~invert.poles.refine` (lmfit and covariance),
:mod:`~invert.poles.fractions` (Gram matrices of partial fractions in O(m n)),
:mod:`~invert.poles.extract` (the pipeline), :mod:`~invert.poles.report`,
:mod:`~invert.poles.figures`, :mod:`~invert.poles.cli`.
"""

from invert.poles.extract import PoleResult, extract_poles
from invert.poles.model import PoleModel
from invert.poles.spectrum import Spectrum, read_spectrum, spectrum_from_arrays

__all__ = ["PoleModel", "PoleResult", "Spectrum", "extract_poles", "read_spectrum",
           "spectrum_from_arrays"]
