"""Packings: parameters, initial placement, contact forces, the settling protocol, the result.

:mod:`~simulate.packing.params` (checked before work), :mod:`~simulate.packing.placement`
(sequential insertion), :mod:`~simulate.packing.forces` (energy, forces, sparse Hessian),
:mod:`~simulate.packing.settle` (deposition → FIRE → Newton), :mod:`~simulate.packing.result`
(the settled packing, its files and profiles).
"""
