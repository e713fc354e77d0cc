"""The BenchMARL task: a BenchMARL algorithm trains on a dqtcp scenario and is judged by dqtcp.

BenchMARL pins an older TorchRL than the ``torchrl`` extra, so these run in their own venv
(``make test-benchmarl``, which CI runs too); in the dev venv they are skipped.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("benchmarl")


def test_a_benchmarl_algorithm_trains_on_a_dqtcp_task_and_is_scored_on_held_out_layouts(tmp_path):
    import torch
    from benchmarl.algorithms import IqlConfig
    from benchmarl.experiment import Experiment
    from benchmarl.models.mlp import MlpConfig

    from dqtcp.experiments.benchmarl_task import BenchmarlPolicy, DqtcpTask, experiment_config
    from dqtcp.judge.heldout import heldout_layouts, run
    from dqtcp.world.observation import obs_size

    torch.set_num_threads(1)
    task = DqtcpTask.of("paper-kcov", layout="random")
    env = task.get_env_fun(6, False, 0, "cpu")()
    assert env.batch_size == (6,)  # the engine's batch, so BenchMARL steps all its worlds in one call
    assert task.group_map(env) == {"uav": [f"uav_{i}" for i in range(4)]}
    assert task.observation_spec(env)["uav", "observation"].shape == (4, obs_size(task.scenario))
    config = experiment_config(  # the module docstring's default experiment, made small
        evaluation=False,
        create_json=False,
        save_folder=str(tmp_path),
        checkpoint_at_end=False,
        max_n_frames=1200,
        off_policy_collected_frames_per_batch=1200,
        off_policy_n_envs_per_worker=4,
        off_policy_n_optimizer_steps=10,
        off_policy_memory_size=5000,
    )
    assert config.loggers == ["csv"]
    experiment = Experiment(
        task=task,
        algorithm_config=IqlConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=config,
    )
    experiment.run()
    assert experiment.total_frames == 1200
    assert list(tmp_path.rglob("*.csv")), "the CSV logger wrote nothing"
    episodes = run(task.scenario, BenchmarlPolicy(experiment), heldout_layouts(task.scenario, 20, 2026))
    ratio = episodes.k_coverage_ratio
    assert ratio is not None and ratio.shape == (20,) and np.all((ratio >= 0) & (ratio <= 1))
    assert np.all(episodes.metrics["steps"] == task.scenario.max_steps)


def test_every_swept_setting_builds_its_configs_and_a_wrong_field_is_refused_by_name(monkeypatch):
    from benchmarks import benchmarl_kcov as bench

    jobs = bench.sweep_jobs(5)
    assert {(a, s) for a, s, *_ in jobs} >= {("mappo", "lr5e-4-entropy"), ("qmix", "lr5e-4-eps50k")}
    assert ("qmix", "lr5e-4-entropy") not in {(a, s) for a, s, *_ in jobs}  # entropy is the policy learners'
    assert {("ippo", "lr5e-4-minibatch1200"), ("vdn", "lr5e-4-batch512")} <= {(a, s) for a, s, *_ in jobs}
    assert {(seed, layouts_seed) for *_, seed, layouts_seed in jobs} == {(0, bench.VALIDATION_SEED)}
    done = {"algorithm": "vdn", "settings": "lr5e-4-batch512", "minutes": 5, "layouts_seed": bench.VALIDATION_SEED}
    tested = {**done, "algorithm": "qmix", "layouts_seed": bench.TEST_SEED}  # a test run is not a sweep's
    rest = {(a, s) for a, s, *_ in bench.sweep_jobs(5, [done, tested])}
    assert rest == {(a, s) for a, s, *_ in jobs} - {("vdn", "lr5e-4-batch512")}
    assert len(bench.sweep_jobs(25, [done])) == len(jobs)  # another budget sweeps again
    for algorithm, settings, *_ in jobs:
        config, algorithm_config, model, critic = bench.configs(algorithm, settings)
        setting = bench.SETTINGS[settings]
        for target, changes in (
            (config, setting.experiment),
            (algorithm_config, setting.algorithm),
            (model, setting.model),
        ):
            assert {key: getattr(target, key) for key in changes} == changes
        assert critic.num_cells == model.num_cells and config.loggers == []
    monkeypatch.setitem(bench.SETTINGS, "typo", bench.Setting("typo", {"learning_rate": 1e-3}))
    with pytest.raises(AttributeError, match=r"'typo'.*ExperimentConfig has no field 'learning_rate'"):
        bench.configs("mappo", "typo")


def test_the_test_runs_take_each_algorithm_at_its_best_setting_on_the_validation_layouts_only():
    from benchmarks.benchmarl_kcov import TEST_SEED, VALIDATION_SEED, best_settings

    def row(algorithm: str, settings: str, ratio: float, layouts_seed: int) -> dict[str, object]:
        return {"algorithm": algorithm, "settings": settings, "ratio": ratio, "layouts_seed": layouts_seed}

    rows = [
        row("mappo", "lr5e-4", 0.30, VALIDATION_SEED),
        row("mappo", "lr2e-3", 0.35, VALIDATION_SEED),
        row("mappo", "lr5e-4-small", 0.90, TEST_SEED),  # a test score never picks a setting
        row("qmix", "lr5e-4-eps50k", 0.10, VALIDATION_SEED),
    ]
    assert best_settings(rows) == {"mappo": "lr2e-3", "qmix": "lr5e-4-eps50k"}
