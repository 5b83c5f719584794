"""The physical model of the simulator: grain materials, the container, the Hertz law, contacts.

:mod:`~simulate.model.material` (density, shear modulus, Poisson ratio),
:mod:`~simulate.model.container` (side walls, floor, periodic y),
:mod:`~simulate.model.hertz` (Eqs. 19-20), :mod:`~simulate.model.contacts`
(the contact list handed to the matrices of Eqs. 21-22).
"""
