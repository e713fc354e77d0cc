"""The agents' observation: one float32 vector per UAV, shared by every environment and the trainer.

Layout of the vector of UAV i (version 1; any change bumps the environments' version):

=========================  =====  =====================================================
part                       size   value
=========================  =====  =====================================================
own cell                   2      x / (W - 1), y / (H - 1), in [0, 1]
other UAVs (index order)   2(n-1) (x_o - x_i) / (W - 1), (y_o - y_i) / (H - 1), in [-1, 1]
each target j              4m     (x_j - x_i) / (W - 1), (y_j - y_i) / (H - 1), in [-1, 1];
                                  1 if target j lies within R of UAV i, else 0;
                                  c_j / n, its coverage degree at the last step, in [0, 1]
time left                  1      (max_steps - t) / max_steps, in [0, 1]
=========================  =====  =====================================================

Offsets rather than absolute target cells make the code of "where to go" the same wherever the layout
lies, and the in-range flag gives the agent its sensor's footprint, so what a scan would earn is a
simple function of the input. Everything is a function of the cells, the degrees and the time, so the
problem stays Markov. Time left is part of the state, so the time limit is part of the MDP and the last
step needs no bootstrap.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dqtcp.engine import World
from dqtcp.scenario import Scenario


def obs_size(scenario: Scenario) -> int:
    """Length of one UAV's observation vector."""
    return 2 + 2 * (scenario.n_uavs - 1) + 4 * scenario.n_targets + 1


def obs_bounds(scenario: Scenario) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Lower and upper bounds of the observation vector, for a Gymnasium Box."""
    n, m = scenario.n_uavs, scenario.n_targets
    low = np.concatenate([np.zeros(2), -np.ones(2 * (n - 1)), np.tile([-1.0, -1.0, 0.0, 0.0], m), [0.0]])
    return low.astype(np.float32), np.ones(obs_size(scenario), dtype=np.float32)


def observe(world: World) -> NDArray[np.float32]:
    """Observations of every UAV in every environment, shape (B, n, obs_size)."""
    sc = world.scenario
    b, n, m = world.batch, sc.n_uavs, sc.n_targets
    scale = np.array([sc.width - 1, sc.height - 1], dtype=np.float64)
    pos = world.uav_pos
    out = np.empty((b, n, obs_size(sc)), dtype=np.float32)
    out[..., 0:2] = pos / scale
    col = 2
    if n > 1:
        rel = (pos[:, None, :, :] - pos[:, :, None, :]) / scale  # rel[b, i, o] = pos_o - pos_i
        others = ~np.eye(n, dtype=bool)
        out[..., col : col + 2 * (n - 1)] = rel[:, others].reshape(b, n, 2 * (n - 1))
        col += 2 * (n - 1)
    diff = world.target_pos[:, None, :, :] - pos[:, :, None, :]  # (B, n, m, 2)
    per_target = np.empty((b, n, m, 4), dtype=np.float64)
    per_target[..., 0:2] = diff / scale
    per_target[..., 2] = (diff * diff).sum(-1) <= world.radius_sq
    per_target[..., 3] = (world.degree / n)[:, None, :]
    out[..., col : col + 4 * m] = per_target.reshape(b, n, 4 * m)
    out[..., -1] = ((sc.max_steps - world.t) / sc.max_steps)[:, None]
    return out


def decode(
    obs: NDArray[np.float32], scenario: Scenario
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Recover from observations (B, n, D) each UAV's cell (B, n, 2), the target cells (B, m, 2) and
    the fraction of the episode left (B,): what a hand-written policy needs, read from the one layout."""
    scale = np.array([scenario.width - 1, scenario.height - 1], dtype=np.float64)
    own = np.rint(obs[..., 0:2] * scale).astype(np.int64)
    col = 2 + 2 * (scenario.n_uavs - 1)
    per_target = obs[:, 0, col : col + 4 * scenario.n_targets].reshape(obs.shape[0], scenario.n_targets, 4)
    targets = own[:, 0, None, :] + np.rint(per_target[..., 0:2] * scale).astype(np.int64)
    return own, targets, obs[:, 0, -1].astype(np.float64)
