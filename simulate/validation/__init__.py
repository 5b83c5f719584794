"""Validation runs: simulate → measured-frequencies CSV → invert → compare with the truth.

``params`` (:class:`~simulate.validation.params.ValidationParams`, every option of
``granular-dos validate``), ``pipeline`` (:func:`~simulate.validation.pipeline.run_validation`,
the one library call), ``compare`` (the comparison statistics), ``ensemble`` and the
``executor`` that runs its members, ``paper`` (the paper's case), ``heavy_damping`` (every ξ
estimator against the best single ξ), ``poles`` (the experimental path through M̃(ω) and its
poles) and ``report`` (validation.md and validation.html). The command line is
:mod:`simulate.cli.validate`.
"""
