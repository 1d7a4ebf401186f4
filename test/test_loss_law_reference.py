"""
The viscous and structural laws as plug-ins compute exactly what the model computed before.

``test/data/loss_law_reference.npz`` was written by ``scripts/make_loss_law_reference.py`` on
the commit before issue 15 moved the two laws out of the model's branches into
``model.loss_laws`` (after the Eq. 46 datum commit). Every array is recomputed here and must
be bit-identical: every ``Solution`` field and flag of both tires and laws over a spread of
points, the onsets, the inverse, the profiles, the calibration and a small table build.
"""

import importlib.util

import numpy as np
import pytest


@pytest.fixture(scope='module')
def recomputed(source_root):
    path = source_root / 'scripts' / 'make_loss_law_reference.py'
    spec = importlib.util.spec_from_file_location('make_loss_law_reference', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.compute()


@pytest.fixture(scope='module')
def reference(source_root):
    with np.load(source_root / 'test' / 'data' / 'loss_law_reference.npz') as data:
        return {name: data[name] for name in data.files}


def test_every_reference_array_is_recomputed(recomputed, reference):
    assert sorted(recomputed) == sorted(reference)
    assert len(reference) > 400


def test_recomputed_arrays_are_bit_identical(recomputed, reference):
    different = []
    for name, expected in reference.items():
        got = np.asarray(recomputed[name])
        same = (got.dtype == expected.dtype and got.shape == expected.shape
                and np.array_equal(got, expected, equal_nan=got.dtype.kind == 'f'))
        if not same:
            different.append(name)
    assert different == []
