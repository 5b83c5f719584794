"""granular-dos simulator: the synthetic truth for the inversion.

Frictionless Hertz spheres settled under gravity in a container, their
stiffness and damping matrices, and the damped complex frequencies at any ξ
(Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015), Sec. III).
"""

from invert.common.versions import __version__

__all__ = ["__version__"]
