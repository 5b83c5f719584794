"""Figures of the simulator: packings, spectra, the effective mass, validation runs and
ensembles, and the animation of the complex frequencies as ξ grows.
"""
