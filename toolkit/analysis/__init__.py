"""Analysis: motion-quality metrics, their definitions, a data set's tables and the paper's statistics.

Owns :mod:`~toolkit.analysis.metrics` (SPARC, path variability, path difference, displacements),
:mod:`~toolkit.analysis.definitions` (the paper's and the authors' scripts' variants),
:mod:`~toolkit.analysis.dataset` (``analyze``: every log of a data set to trial and summary tables),
:mod:`~toolkit.analysis.stats` (GLM, ANOVA and Tukey comparisons; ``pairs.csv``) and
:mod:`~toolkit.analysis.paper_tables` (tables in the authors' format, read and checked for ``synergy stats``).

May import: :mod:`toolkit.recordings` and the layers below it.
"""
