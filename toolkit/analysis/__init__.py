"""Analysis: motion-quality metrics, their definitions, a data set's tables and the paper's statistics.

Owns :mod:`~toolkit.analysis.metrics` (SPARC, path variability, path difference, displacements),
:mod:`~toolkit.analysis.definitions` (the paper's and the authors' scripts' variants),
:mod:`~toolkit.analysis.trial_metrics` (``trial_metrics``: one trial's numbers and paths),
:mod:`~toolkit.analysis.subjects` (which subjects, each in the population or a case study),
:mod:`~toolkit.analysis.tables` (the trial and summary tables, with what needs other trials),
:mod:`~toolkit.analysis.dataset` (``analyze``: every log of a data set on worker processes, with a
per-trial cache, to those tables), :mod:`~toolkit.analysis.stats` (GLM, ANOVA and Tukey comparisons;
``pairs.csv``) and :mod:`~toolkit.analysis.paper_tables` (tables in the authors' format, read and
checked for ``synergy stats``, written from an analysis).

May import: :mod:`toolkit.recordings` and the layers below it.
"""
