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


def test_team_sizes_page_gives_the_iqm_of_recipes_with_three_seeds_from_the_saved_scores(tmp_path, monkeypatch):
    from benchmarks import team_sizes
    from benchmarks.common import iqm_text

    monkeypatch.setattr(team_sizes, "REPORT", tmp_path / "team_sizes.md")

    def row(policy: str, ratios: list[float], combination: list[int], learned: bool = True) -> dict[str, object]:
        return {
            "combination": combination,
            "policy": policy,
            "learned": learned,
            "ratios": ratios,
            "full": ratios,
            "returns": [100.0] * len(ratios),
            "seconds": 1.0,
        }

    small, large = [4, 2, 5, 20, 30], [8, 3, 10, 24, 40]
    saved = {
        "recipes": "`a`, `b`",
        "base": "4 UAVs",
        "layouts": 200,
        "seed": 2026,
        "rows": [
            row("a", [0.9, 0.8, 1.0], small),
            row("b", [0.5, 0.6], small),
            row("greedy placement", [1.0], small, False),
            row("a", [0.7, 0.6, 0.8], large),
            row("b", [0.4, 0.5], large),
        ],
    }
    team_sizes.report(saved)
    page = (tmp_path / "team_sizes.md").read_text()
    assert f"| a (zero-shot) | 3 | 0.900 ± 0.248 | {iqm_text([[0.9, 0.8, 1.0]])} |" in page
    assert "| b (zero-shot) | 2 | 0.550 ± 0.635 | - |" in page  # two seeds: no IQM interval worth giving
    assert f"a {iqm_text([[0.9, 0.8, 1.0], [0.7, 0.6, 0.8]])}" in page and "b [" not in page


def test_paper_single_table_gives_the_iqm_over_seeds_only_where_every_seed_got_there():
    from benchmarks import paper_single

    def run(variant: str, seed: int, episodes: int | None, final: float) -> dict[str, object]:
        return {
            "variant": variant,
            "seed": seed,
            "episodes_to_099": episodes,
            "seconds_to_099": None if episodes is None else episodes / 100,
            "final": final,
            "wall": 6.0,
        }

    finals = [1.0, 0.96, 0.99, 0.97]
    rows = [run("default", s, e, f) for s, e, f in zip(range(11, 15), (160, 200, 384, 180), finals)]
    rows += [run("huber loss", s, e, 0.9) for s, e in zip(range(11, 14), (200, None, 300))]
    table = paper_single.table(rows)
    default = next(line for line in table.splitlines() if line.startswith("| default |"))
    assert f"| {iqm_text([[160, 200, 384, 180]], 0)} |" in default
    assert f"| {iqm_text([finals])} |" in default
    huber = next(line for line in table.splitlines() if line.startswith("| huber loss |"))
    assert huber.startswith("| huber loss | 2/3 | 250 | - |")  # a seed that never got there has no count
    assert f"| {iqm_text([[0.9] * 3])} |" in huber


def _add_slowly(job: tuple[str, int]) -> None:
    import time
    from pathlib import Path

    from benchmarks.common import update_saved

    def add(saved: list[int]) -> list[int]:
        time.sleep(0.2)  # a run's merge, stretched so that the four overlap
        return [*saved, job[1]]

    update_saved(Path(job[0]), add, [])


def test_runs_saved_by_processes_at_once_are_all_kept(tmp_path):
    import json
    import multiprocessing as mp

    path = tmp_path / "rows.json"
    with mp.get_context("spawn").Pool(4) as pool:
        pool.map(_add_slowly, [(str(path), i) for i in range(4)])
    assert sorted(json.loads(path.read_text())) == [0, 1, 2, 3]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rows.json", "rows.json.lock"]  # no copy left behind
