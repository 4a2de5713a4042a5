"""Reproducing the paper's tables: the ``seeknet eval`` harness, metrics with CIs, figures.

- :mod:`~seeknet_core.evaluation.stats`: Student-t confidence intervals over episodes.
- :mod:`~seeknet_core.evaluation.tables`: Table I / II aggregation, CSV and markdown.
- :mod:`~seeknet_core.evaluation.paper`: the paper's reported numbers.
"""
