"""granular-dos inversion library.

From measured complex resonance frequencies of a damped granular medium to the
damping parameter ξ, the undamped frequencies ω0 of every mode, the undamped
density of states and the deviation from proportional damping, following
Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015).

Conventions: ω in rad/s with time dependence e^{-iωt} (decaying modes have
Im ω < 0); ξ in s.
"""

from invert.common.versions import __version__

__all__ = ["__version__"]
