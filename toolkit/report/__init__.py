"""The paper's Results section from raw logs: claims, verdicts, figures and the report document.

Owns :mod:`~toolkit.report.claims` (the shipped ``claims.json`` loaded, each claim's verdict from
the statistics, what the data set cannot test), :mod:`~toolkit.report.coverage` (the logs the data
set lacks against the protocol's sequence), :mod:`~toolkit.report.figure_set` (the report's
figures, cached by a hash of the data they draw, drawn on forked workers) and
:mod:`~toolkit.report.document` (``build_report``: analysis, statistics, claims and figures into
``report.md``/``report.html`` and the tables, written as one set).

May import: :mod:`toolkit.analysis`, :mod:`toolkit.viz` and the layers below them.
"""
