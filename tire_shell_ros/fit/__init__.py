"""
Fitting tire-file constants to observations: weighted least squares over the model.

Layer: after ``table`` and before ``figures`` (test_imports.LAYERS). It solves the model
(``model.solve``) and reads tire files (the top-level ``tire_file``), nothing above them; the
claims table (figures) and the CLI build on it.

- ``tire_keys``: a tire file's dotted keys, read and set, the ``Tire`` rebuilt from them.
- ``quantities``: the value of an observed quantity (a solve field, the patch length, a
  crossover or peak speed) at an operating point.
- ``observations``: the observation file (YAML), loaded and checked.
- ``solver``: the bounded weighted least squares, standard errors and warnings.
- ``output``: the fitted tire files.
"""
