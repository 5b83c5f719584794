"""Spectra of a contact network: matrices (Eqs. 4, 21, 22), damped and undamped solvers
(Eqs. 5, 9, 23), the per-mode truth, trajectories ω_n(ξ), the effective mass M̃(ω) and its
poles, and the large-N methods (KPM/SLQ DOS, shift-invert windows, the first-order fast path).
"""
