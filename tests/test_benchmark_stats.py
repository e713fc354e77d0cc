import math

import numpy as np
import pytest
from benchmarks.common import iqm, iqm_text


def test_the_iqm_is_the_mean_of_the_middle_half_and_its_interval_holds_it():
    scores = [0.2, 0.9, 0.5, 0.4, 0.7, 0.1, 0.8, 0.6]
    point, low, high = iqm([scores])
    assert point == pytest.approx(np.mean([0.4, 0.5, 0.6, 0.7]))
    assert low <= point <= high and (low, high) != (point, point)
    assert iqm([scores]) == (point, low, high)  # a fixed seed: the same interval every time


def test_strata_are_resampled_apart_so_a_constant_task_adds_no_width():
    varied = [0.5, 0.7, 0.9, 0.6, 0.8]
    _, low_alone, high_alone = iqm([varied])
    point, low, high = iqm([varied, [1.0] * 5])
    assert point == pytest.approx(np.mean(sorted(varied + [1.0] * 5)[2:8]))
    assert high - low < high_alone - low_alone  # the constant stratum never moves
    assert iqm([varied, [1.0]])[0] == pytest.approx(np.mean(sorted([*varied, 1.0])[1:5]))


def test_one_score_has_no_interval():
    point, low, high = iqm([[0.97]])
    assert point == 0.97 and math.isnan(low) and math.isnan(high)
    assert iqm_text([[0.97]]) == "0.970" and iqm_text([[1.0, 1.0]]) == "1.000 [1.000, 1.000]"


def test_swarm_parts_combine_with_a_later_row_replacing_an_earlier_one_where_it_stood():
    from benchmarks import swarm

    def record(n: int, policy: str, ratio: float) -> dict:
        return {"n": n, "policy": policy, "layouts": 200, "ratios": [ratio]}

    old = {"records": [record(4, "learned", 0.9), record(4, "greedy", 1.0), record(8, "learned", 0.8)]}
    new = {"records": [record(4, "learned", 1.0), record(8, "untrained", 0.7)]}
    rows = [(r["n"], r["policy"], r["ratios"][0]) for r in swarm.combined([old, new])]
    assert rows == [(4, "learned", 1.0), (4, "greedy", 1.0), (8, "learned", 0.8), (8, "untrained", 0.7)]


def test_a_swarm_rows_share_of_the_reach_bound_is_measured_from_never_sensing():
    from benchmarks import swarm

    record = {"n": 4, "layouts": 200, "returns": [600.0, 800.0]}
    bounds = [{"n": 4, "layouts": 200, "mean": 1000.0, "no_coverage": -1000.0}]
    assert swarm._share(record, bounds) == swarm.interval([0.8, 0.9])  # (600 + 1000) / 2000, (800 + 1000) / 2000
    assert swarm._share(record, [{**bounds[0], "layouts": 50}]) == "-"  # a bound on other layouts says nothing
