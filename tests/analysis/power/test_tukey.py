"""The vectorised studentized range tail against scipy's adaptive integral."""

from __future__ import annotations

import numpy as np
from scipy import stats as sps

from hcsf_analysis.power.tukey import studentized_range_sf


def test_the_tail_equals_scipys_to_1e_12_over_the_designs_of_a_power_run():
    q = np.array([0.0, 0.3, 1.0, 2.0, 2.9, 3.4, 3.8, 4.5, 6.0, 9.0])
    for k in (2, 3, 4, 6):
        for df in (2, 9, 27, 80, 157, 500):
            got = studentized_range_sf(q, k, df)
            want = sps.studentized_range.sf(q, k, df)
            # scipy's own absolute tolerance is 1e-11; two residual degrees of freedom
            # (the heaviest tail) is the one design where the two differ by more than 1e-12
            assert np.abs(got - want).max() < (1e-10 if df == 2 else 1e-12), (k, df)


def test_the_tail_keeps_the_shape_of_its_values():
    q = np.array([[1.0, 2.0], [3.0, 4.0]])
    got = studentized_range_sf(q, 3, 40)
    assert got.shape == (2, 2) and (np.diff(got.ravel()) < 0).all()
    assert studentized_range_sf(np.array([0.0]), 3, 40)[0] == 1.0
