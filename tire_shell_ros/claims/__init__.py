"""
The report's checkable claims against the model, with both constant sets: docs/claims.md.

Layer: after ``figures`` and before ``bag`` (test_imports.LAYERS). It evaluates the observation
file of the report (``fit.observations``, ``fit.quantities``), reuses the figures' sweeps
(``figures.series``) and reads tire files (the top-level ``tire_file``); nothing above it.

- ``record``: a claim, its finding with each constant set, the verdicts and the number formats.
- ``quoted``: the report's quoted numbers, one row per entry of config/observations/report.yaml.
- ``checks``: the stated trends and the report's own inconsistencies, computed.
- ``fits``: the fits of one shell constant at a time, compared; the record they leave.
- ``page``: the Markdown page and the JSON of ``tire-shell claims``.
"""
