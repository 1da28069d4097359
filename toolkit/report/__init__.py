"""The paper's Results section from raw logs: claims, verdicts and the report document.

Owns :mod:`~toolkit.report.document` (``build_report``: analysis, statistics, figures, claims into
``report.md``/``report.html``) and the shipped claims (``claims.json``).

May import: :mod:`toolkit.analysis`, :mod:`toolkit.viz` and the layers below them.
"""
