"""Validation runs: simulate → measured-frequencies CSV → invert → compare with the truth.

The pipeline, ensembles over packings and the executor that runs them, the paper's case,
heavy damping against its limit, the experimental path through M̃(ω) and its poles, and the
validation reports.
"""
