"""Who watches what: a DQN whose actions are sets of targets to watch (``train.learner = "assign"``).

k-coverage is a question of which UAVs watch which targets, and a cell is worth only the set of
targets it covers. At the start of an episode the team's plan is decoded one UAV after another: UAV i
rates every candidate set (the largest sets a cell no earlier UAV took still covers) with the choices
of UAVs 0..i-1 in view (how many UAVs each target already has), takes the best, and claims the free
cell of it nearest its start. The ratings are Q-values: the decisions of one episode are a short chain
whose one reward, after the last UAV's choice, is the episode's learning return (the team reward
summed over the episode, under the scenario's objective), so TD learning finds what each choice leads
to, travel and blocking included. The plan's cells then go to the UAVs by the shortest total way and
a pilot flies them there (:mod:`dqtcp.policies.pilot`, ``train.pilot``): this learner chooses
places, not moves.

No weight depends on the grid, the number of UAVs or of targets: a candidate is described by shares,
counts and times, and the candidates see each other through attention, so one network plays any team
size zero-shot.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from dqtcp.config import AgentConfig, RunConfig
from dqtcp.learn.decisions import FEATURES, DecisionReplay, candidate_cap
from dqtcp.learn.dqn import learning_rate, linear_epsilon
from dqtcp.learn.networks import Layers
from dqtcp.learn.qlearning import QLearning, TDBatch
from dqtcp.policies.baselines import make_pilot
from dqtcp.policies.pilot import CACHED_LAYOUTS, Pilot, grid_distances
from dqtcp.policies.placement import cover_matrix
from dqtcp.policies.plan_search import improve, rating
from dqtcp.world import engine
from dqtcp.world.engine import WorldView
from dqtcp.world.observation import view_of
from dqtcp.world.scenario import Scenario


@dataclasses.dataclass(frozen=True)
class CoverSets:
    """What the cells of one layout can watch: every distinct set of targets some cell covers."""

    cells: NDArray[np.int64]
    """(c, 2) every cell that covers a target."""
    set_of: NDArray[np.int64]
    """(c,) the set each cell covers, an index into ``sets``."""
    sets: NDArray[np.bool_]
    """(S, m) the distinct sets, the largest first."""
    inside: NDArray[np.bool_]
    """(S, S) whether set a lies strictly inside set b."""
    by_set: NDArray[np.int64]
    """(c,) the cells ordered by their set, so each set's cells lie together."""
    bounds: NDArray[np.int64]
    """(S,) where each set's cells start in ``by_set``."""


def cover_sets(scenario: Scenario, targets: NDArray[np.int64]) -> CoverSets:
    """The sets of targets the cells of one layout cover, and which cell covers which."""
    cells, covers = cover_matrix(scenario, targets)
    useful = covers.any(1)
    cells, covers = cells[useful], covers[useful]
    if len(cells) == 0:
        m = covers.shape[1]
        none = np.zeros(0, np.int64)
        return CoverSets(np.zeros((0, 2), np.int64), none, np.zeros((0, m), bool), np.zeros((0, 0), bool), none, none)
    unique, inverse = np.unique(covers, axis=0, return_inverse=True)
    order = np.argsort(-unique.sum(1), kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    sets = unique[order]
    size = sets.sum(1)
    shared = sets.astype(np.float32) @ sets.T.astype(np.float32)  # exact: counts of at most m targets
    inside = (shared == size[:, None]) & (size[:, None] < size[None])  # a inside b, and smaller
    set_of = rank[inverse.ravel()]
    by_set = np.argsort(set_of, kind="stable")
    bounds = np.searchsorted(set_of[by_set], np.arange(len(sets)))
    return CoverSets(cells, set_of, sets, inside, by_set, bounds)


def candidates(sets: CoverSets, taken: NDArray[np.bool_], cap: int | None = None) -> NDArray[np.int64]:
    """The cover sets a UAV may choose once the ``taken`` cells are gone: those some free cell covers
    and no free cell covers more of (at most ``cap``, the largest first). When the one cell that
    watches three targets is taken, the cells that watch two of them become the candidates, which is
    how a second UAV joins the first on them."""
    free = np.bincount(sets.set_of[~taken], minlength=len(sets.sets)) > 0
    return np.flatnonzero(free & ~(sets.inside & free[None]).any(1))[:cap]


class Planner:
    """Decodes the team's plan for a batch of layouts, one UAV after another, from the start cells."""

    def __init__(self, scenario: Scenario, cap: int | None = None) -> None:
        self.scenario = scenario
        self.cap = cap
        self.starts = np.array(scenario.start_cells, dtype=np.int64)
        self._fields = (
            None
            if scenario.no_fly_mask is None
            else np.stack([grid_distances(scenario, (int(x), int(y))) for x, y in self.starts])
        )
        self._sets: dict[bytes, CoverSets] = {}

    def sets(self, targets: NDArray[np.int64]) -> CoverSets:
        key = targets.tobytes()
        if key not in self._sets:
            if len(self._sets) >= CACHED_LAYOUTS:
                self._sets.clear()
            self._sets[key] = cover_sets(self.scenario, targets)
        return self._sets[key]

    def _distances(self, cells: NDArray[np.int64]) -> NDArray[np.int64]:
        """(n, c) steps from each UAV's start to each cell."""
        if self._fields is None:
            return np.abs(self.starts[:, None, :] - cells[None]).sum(-1)
        return self._fields[:, cells[:, 0], cells[:, 1]]

    def decode(
        self, layouts: NDArray[np.int64], choose: Callable[[NDArray[np.float32]], NDArray[np.int64]]
    ) -> tuple[NDArray[np.int64], NDArray[np.float32], NDArray[np.int64], NDArray[np.float32]]:
        """Each UAV's goal (B, n, 2), the features of the candidates it chose from (B, n, C, FEATURES),
        the one it chose (B, n), -1 where it had none (it then scans where it starts), and the share of
        the targets its choice newly k-covers in the plan (B, n: the plan's static k-coverage, summed over
        its decisions). ``choose``
        maps features (b, C, FEATURES) to one candidate per row; C is the cap, or else the most
        candidates any decision of the batch had."""
        sc = self.scenario
        n, b = sc.n_uavs, len(layouts)
        sets = [self.sets(t) for t in layouts]
        goals = np.broadcast_to(self.starts, (b, n, 2)).copy()
        choices = np.full((b, n), -1, dtype=np.int64)
        gains = np.zeros((b, n), dtype=np.float32)
        distances = [self._distances(s.cells) for s in sets]
        degree = np.zeros((b, sc.n_targets), dtype=np.int64)
        taken = [np.zeros(len(s.cells), dtype=bool) for s in sets]
        rows: list[list[NDArray[np.float32]]] = [[] for _ in range(n)]
        for i in range(n):
            options = [candidates(s, taken[e], self.cap) for e, s in enumerate(sets)]
            rows[i] = [self._features(s, options[e], distances[e], taken[e], degree[e], i) for e, s in enumerate(sets)]
            deciding = [e for e in range(b) if len(options[e])]
            if not deciding:
                continue
            picks = choose(_padded([rows[i][e] for e in deciding], self.cap))
            for e, pick in zip(deciding, picks.tolist()):
                s, chosen = sets[e], options[e][pick]
                free = np.flatnonzero((s.set_of == chosen) & ~taken[e])
                cell = free[np.argmin(distances[e][i, free])]
                taken[e][cell] = True
                goals[e, i] = s.cells[cell]
                before = int((degree[e] >= sc.k).sum())
                degree[e] += s.sets[chosen]
                gains[e, i] = (int((degree[e] >= sc.k).sum()) - before) / max(1, sc.n_targets)
                choices[e, i] = pick
        goals = self._matched(goals)
        features = np.stack(
            [_padded(rows[i], self.cap or max(1, max(len(r) for rs in rows for r in rs))) for i in range(n)], 1
        )
        return goals, features, choices, gains

    def searched(self, layouts: NDArray[np.int64], goals: NDArray[np.int64]) -> NDArray[np.int64]:
        """Each layout's plan (B, n, 2) finished by local search (:func:`dqtcp.policies.plan_search.improve`)
        over the cells that cover a target, then given to the UAVs by the shortest total way again."""
        out = goals.copy()
        for e, (targets, plan) in enumerate(zip(layouts, goals)):
            cells, covers, chosen = self.plan_cells(targets, plan)
            out[e] = cells[improve(covers, self._distances(cells), chosen, self.scenario)]
        return self._matched(out)

    def rating(self, targets: NDArray[np.int64], plan: NDArray[np.int64]) -> tuple[int, float, int]:
        """A plan's k-covered targets, reward per step and progress, the UAVs on their cells at once."""
        _, covers, chosen = self.plan_cells(targets, plan)
        return rating(covers, chosen, self.scenario)

    def plan_cells(
        self, targets: NDArray[np.int64], plan: NDArray[np.int64]
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_], NDArray[np.int64]]:
        """The cells a plan may use (C, 2): those that cover a target, then the plan's own cells that
        cover none; which targets each covers (C, m); and each UAV's cell among them (n,)."""
        s = self.sets(targets)
        index = {(int(x), int(y)): c for c, (x, y) in enumerate(s.cells)}
        idle = list(dict.fromkeys((int(x), int(y)) for x, y in plan if (int(x), int(y)) not in index))
        index.update({cell: len(s.cells) + j for j, cell in enumerate(idle)})
        cells = np.concatenate([s.cells, np.array(idle, dtype=np.int64).reshape(-1, 2)])
        covers = np.concatenate([s.sets[s.set_of], np.zeros((len(idle), s.sets.shape[1]), dtype=bool)])
        return cells, covers, np.array([index[(int(x), int(y))] for x, y in plan], dtype=np.int64)

    def travel(self, goals: NDArray[np.int64]) -> NDArray[np.int64]:
        """(B,) the steps all UAVs need from their starts to their goals (B, n, 2), blocking aside."""
        if self._fields is None:
            return np.abs(goals - self.starts[None]).sum((-1, -2))
        n = len(self.starts)
        return self._fields[np.arange(n)[None], goals[..., 0], goals[..., 1]].sum(-1)

    def _matched(self, goals: NDArray[np.int64]) -> NDArray[np.int64]:
        """The plan's cells (B, n, 2) given to the UAVs by the shortest total way there: UAVs that
        chose in turn may otherwise cross, and two UAVs flying head-on into each other wait forever."""
        from scipy.optimize import linear_sum_assignment

        out = goals.copy()
        for e, cells in enumerate(goals):
            if self._fields is None:
                cost = np.abs(self.starts[:, None, :] - cells[None]).sum(-1)
            else:
                cost = self._fields[:, cells[:, 0], cells[:, 1]]
            rows, cols = linear_sum_assignment(cost)
            out[e, rows] = cells[cols]
        return out

    def _features(
        self,
        s: CoverSets,
        options: NDArray[np.int64],
        distance: NDArray[np.int64],
        taken: NDArray[np.bool_],
        degree: NDArray[np.int64],
        i: int,
    ) -> NDArray[np.float32]:
        """(len(options), FEATURES) what UAV i knows of each candidate, given the choices before it."""
        sc = self.scenario
        n, k, m, steps = sc.n_uavs, sc.k, sc.n_targets, float(sc.max_steps)
        out = np.zeros((len(options), FEATURES), dtype=np.float32)
        if len(options) == 0:
            return out
        far = np.iinfo(np.int64).max // 4
        free, reach = nearest_free(s, taken, distance, options, far)
        mine, later = reach[i], reach[i + 1 :]
        short, completes, done = degree < k, degree == k - 1, degree >= k
        members = s.sets[options]
        alternatives = members.sum(0)
        deficit = np.maximum(0, k - degree).sum()
        after = np.maximum(0, k - degree[None] - members).sum(1)
        rarity = np.where(short, 1.0 / np.maximum(1, alternatives), 0.0)
        remaining = n - 1 - i
        out[:, 0] = 1.0
        out[:, 1] = members.sum(1) / m
        out[:, 2] = (members & completes).sum(1) / m
        out[:, 3] = (members & short).sum(1) / m
        out[:, 4] = (members & done).sum(1) / m
        out[:, 5] = np.minimum(mine, 2 * steps) / steps
        out[:, 6] = (later < mine).mean(0) if remaining else 0.0
        out[:, 7] = np.minimum(later.min(0) if remaining else mine, 2 * steps) / steps
        out[:, 8] = remaining / n
        out[:, 9] = deficit / (k * m)
        out[:, 10] = after / (k * m)
        out[:, 11] = (members & short & (alternatives == 1)).sum(1) / m
        out[:, 12] = (members * rarity).sum(1) / np.maximum(1, (members & short).sum(1))
        out[:, 13] = np.minimum(free, n) / n
        out[:, 14] = k / n
        out[:, 15] = mine >= steps
        out[:, 16] = done.sum() / m
        return out


def nearest_free(
    s: CoverSets, taken: NDArray[np.bool_], distance: NDArray[np.int64], options: NDArray[np.int64], far: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """For each candidate set in ``options``: how many free cells realise it, and (n, C) each UAV's
    ``distance`` to the nearest of them (``far`` where none is free). One pass over the cells, ordered
    by set, instead of a (cells x candidates) table."""
    free = np.bincount(s.set_of[~taken], minlength=len(s.sets))[options]
    open_cells = np.where(taken[None], far, distance)[:, s.by_set]
    return free, np.minimum.reduceat(open_cells, s.bounds, axis=1)[:, options]


def _padded(rows: list[NDArray[np.float32]], width: int | None) -> NDArray[np.float32]:
    """Candidate features of several decisions (each (c, FEATURES)) in one array (b, width, FEATURES)."""
    width = width or max(1, max(len(r) for r in rows))
    out = np.zeros((len(rows), width, FEATURES), dtype=np.float32)
    for e, r in enumerate(rows):
        out[e, : len(r)] = r
    return out


class CandidateQNetwork(nn.Module):
    """Q-values of a variable set of candidates (B, C, FEATURES) -> (B, C): each candidate embedded on
    its own, then every candidate attending to the others (a transformer layer), so what one choice is
    worth can depend on what else there is to choose. Rows that may not be chosen get -1e9."""

    def __init__(self, hidden: int = 128, heads: int = 4) -> None:
        super().__init__()
        self.embed = Layers(nn.Linear(FEATURES, hidden), nn.ReLU(), nn.Linear(hidden, hidden))
        self.mix = nn.TransformerEncoderLayer(hidden, heads, 2 * hidden, dropout=0.0, batch_first=True)
        self.head = Layers(nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        valid = x[..., 0] > 0.5
        h = self.mix(self.embed(x), src_key_padding_mask=~valid)
        return self.head(h).squeeze(-1).masked_fill(~valid, -1e9)


def _greedy(net: nn.Module) -> Callable[[NDArray[np.float32]], NDArray[np.int64]]:
    @torch.no_grad()
    def choose(features: NDArray[np.float32]) -> NDArray[np.int64]:
        return net(torch.from_numpy(features)).argmax(-1).numpy()

    return choose


class AssignmentPolicy:
    """The greedy plan of a cover-set network, flown by a pilot. The plan of a layout is decoded the first
    time the layout is seen and kept; it plays any scenario, whatever its team size or grid.

    With ``samples`` > 1 it also decodes ``samples - 1`` plans that choose by the network's values
    perturbed by Gumbel noise at ``temperature`` (seeded, so play stays deterministic), and flies the
    plan that rates best with the UAVs on their cells (most targets k-covered, then reward per step, then
    progress, then the shortest total way): a search the network guides, with the plan's coverage read
    off the cover sets (the world's geometry), not from an oracle. With ``search`` each plan is first
    finished by local search (:mod:`dqtcp.policies.plan_search`), rated the same way.
    """

    def __init__(
        self,
        net: nn.Module,
        scenario: Scenario,
        pilot: str = "step",
        samples: int = 1,
        temperature: float = 0.02,
        search: bool = False,
    ) -> None:
        self.planner = Planner(scenario)
        self.pilot = make_pilot(scenario, pilot)
        self.net = net
        self.samples = samples
        self.temperature = temperature
        self.search = search
        self._goals: dict[bytes, NDArray[np.int64]] = {}

    def goals(self, layouts: NDArray[np.int64]) -> NDArray[np.int64]:
        """Each UAV's goal cell (B, n, 2) for a batch of layouts."""
        keys = [t.tobytes() for t in layouts]
        new = [e for e, key in enumerate(keys) if key not in self._goals]
        if new:
            if len(self._goals) + len(new) > CACHED_LAYOUTS:
                self._goals.clear()
                new = list(range(len(keys)))
            for e, g in zip(new, self._plans(layouts[new])):
                self._goals[keys[e]] = g
        return np.stack([self._goals[key] for key in keys])

    def _plans(self, layouts: NDArray[np.int64]) -> NDArray[np.int64]:
        planner = self.planner
        goals, _, _, _ = planner.decode(layouts, _greedy(self.net))
        if self.samples <= 1:
            return planner.searched(layouts, goals) if self.search else goals
        rng = np.random.default_rng(0)
        others, _, _, _ = planner.decode(
            np.repeat(layouts, self.samples - 1, axis=0), _perturbed(self.net, self.temperature, rng)
        )
        b, n = goals.shape[:2]
        every = np.concatenate([goals[:, None], others.reshape(b, self.samples - 1, n, 2)], axis=1)
        flat, repeated = every.reshape(-1, n, 2), np.repeat(layouts, self.samples, axis=0)
        if self.search:
            flat = planner.searched(repeated, flat)
        travel = planner.travel(flat)
        merit = [(*planner.rating(t, g), -int(d)) for t, g, d in zip(repeated, flat, travel)]
        best = [max(range(self.samples), key=lambda j: merit[e * self.samples + j]) for e in range(b)]
        return flat.reshape(b, self.samples, n, 2)[np.arange(b), best]

    def act(self, obs: NDArray[np.float32], world: WorldView | None = None) -> NDArray[np.int64]:
        world = world if world is not None else view_of(obs, self.planner.scenario)
        return self.pilot.fly(world, self.goals(world.target_pos))


def _perturbed(
    net: nn.Module, temperature: float, rng: np.random.Generator
) -> Callable[[NDArray[np.float32]], NDArray[np.int64]]:
    @torch.no_grad()
    def choose(features: NDArray[np.float32]) -> NDArray[np.int64]:
        q = net(torch.from_numpy(features)).numpy()
        noisy = q / temperature + rng.gumbel(size=q.shape)
        return np.where(features[..., 0] > 0.5, noisy, -np.inf).argmax(-1)

    return choose


class AssignmentLearner:
    """The team's cover-set DQN: plans at the start of every episode (epsilon-greedy over the cover
    sets), the pilot flies, and each finished episode's decisions go to the replay with its return."""

    def __init__(self, config: RunConfig, seed: int) -> None:
        sc, ac, tc = config.scenario, config.agent, config.train
        self.config = config
        self.n = config.max_uavs
        cap = candidate_cap(sc.replace(n_targets=config.tasks.span("n_targets", sc)[1]))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            online = CandidateQNetwork(ac.hidden[0])
        self.core = QLearning([online], ac)
        self.online, self.optimizer = online, self.core.optimizer
        self.cap = cap
        self.replay = DecisionReplay(tc.buffer_size, cap)
        b = tc.num_envs
        self.planned = np.zeros(b, dtype=bool)
        self.goals = np.zeros((b, self.n, 2), dtype=np.int64)
        self.features = np.zeros((b, self.n, cap, FEATURES), dtype=np.float32)
        self.choices = np.full((b, self.n), -1, dtype=np.int64)
        self.returns = np.zeros(b, dtype=np.float64)
        self.gains = np.zeros((b, self.n), dtype=np.float32)
        self._tasks: dict[Scenario, tuple[Planner, Pilot]] = {}
        self.task(sc)

    def task(self, scenario: Scenario) -> None:
        """Plan and fly on ``scenario`` from now on (a task of the run's distribution); its returns are
        learned in its own units, so tasks of every size weigh alike."""
        if scenario not in self._tasks:
            if len(self._tasks) >= 64:
                self._tasks.clear()
            self._tasks[scenario] = (Planner(scenario, self.cap), make_pilot(scenario, self.config.train.pilot))
        self.scenario = scenario
        self.planner, self.pilot = self._tasks[scenario]
        self.scale = _return_scale(self.config.agent, scenario)

    def act(
        self, obs: NDArray[np.float32], episode: int, rng: np.random.Generator, world: WorldView | None = None
    ) -> tuple[NDArray[np.int64], list[float]]:
        world = world if world is not None else view_of(obs, self.scenario)
        epsilon = linear_epsilon(self.config.agent, episode)
        starting = np.flatnonzero(~self.planned)
        n = self.scenario.n_uavs
        if len(starting):
            layouts = world.target_pos[starting]
            greedy = _greedy(self.online)

            def explore(features: NDArray[np.float32]) -> NDArray[np.int64]:
                picks = greedy(features)
                valid = features[..., 0] > 0.5
                random = np.array([rng.choice(np.flatnonzero(row)) for row in valid])
                return np.where(rng.random(len(picks)) < epsilon, random, picks)

            goals, features, choices, gains = self.planner.decode(layouts, explore)
            self.goals[starting, :n], self.features[starting, :n] = goals, features
            self.choices[starting] = -1
            self.choices[starting, :n] = choices
            self.gains[starting] = 0.0
            self.gains[starting, :n] = gains
            self.returns[starting] = 0.0
            self.planned[starting] = True
        return self.pilot.fly(world, self.goals[:, :n]), [epsilon] * self.n

    def store(
        self,
        obs: NDArray[np.float32],
        actions: NDArray[np.int64],
        step: engine.StepResult,
        next_obs: NDArray[np.float32],
        advice: NDArray[np.int64] | None = None,
    ) -> None:
        self.returns += step.agent_rewards.mean(1)
        for e in np.flatnonzero(step.done):
            decided = self.choices[e] >= 0
            if decided.any():
                own = self.config.agent.plan_credit * self.gains[e, decided]
                self.replay.add(self.features[e, decided], self.choices[e, decided], self.returns[e] * self.scale, own)
            self.planned[e] = False

    def update(self, rng: np.random.Generator, episode: int) -> list[float] | None:
        ac, tc = self.config.agent, self.config.train
        if len(self.replay) < max(tc.learning_starts, ac.batch_size):
            return None
        self.optimizer.lr = learning_rate(ac, episode)
        total = 0.0
        for _ in range(tc.updates_per_step):
            rows, following = self.replay.sample(ac.batch_size, rng)
            total += self.core.td_step(
                TDBatch(
                    obs=[_trimmed(self.replay.features[rows])],
                    actions=[torch.from_numpy(self.replay.actions[rows])],
                    next_obs=[_trimmed(self.replay.features[following])],
                    returns=torch.from_numpy(self.replay.rewards[rows]),
                    discount=torch.from_numpy(~self.replay.last[rows]).float(),  # the plan's last: no successor
                )
            )
        return [total / max(1, tc.updates_per_step)] * self.n

    def policy(self) -> AssignmentPolicy:
        ac = self.config.agent
        return AssignmentPolicy(
            self.online,
            self.config.scenario,
            self.config.train.pilot,
            ac.plan_samples,
            ac.plan_temperature,
            ac.plan_search,
        )

    def replays(self) -> list[DecisionReplay]:
        return [self.replay]

    @property
    def updates(self) -> int:
        return self.core.updates

    def state_dict(self) -> dict[str, Any]:
        return {
            **self.core.state_dict(single=True),
            "episodes": {
                "planned": self.planned.copy(),
                "goals": self.goals.copy(),
                "features": self.features.copy(),
                "choices": self.choices.copy(),
                "returns": self.returns.copy(),
                "gains": self.gains.copy(),
            },
        }

    def load_weights(self, state: dict[str, Any]) -> None:
        self.core.load_weights(state)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.core.load_state_dict(state)
        for name, value in state["episodes"].items():
            have = getattr(self, name)
            value = np.asarray(value)
            if value.shape != have.shape:
                raise ValueError(f"checkpoint's {name!r} has shape {value.shape}, the learner {have.shape}")
            have[...] = value


def _trimmed(features: NDArray[np.float32]) -> torch.Tensor:
    """Features without the columns no row of the batch uses (the cap is far above most layouts' count)."""
    used = np.flatnonzero(features[..., 0].any(0))
    return torch.from_numpy(features[:, : used[-1] + 1 if len(used) else 1])


def _return_scale(agent: AgentConfig, scenario: Scenario) -> float:
    """Returns are learned in units of the largest a step can earn, times the steps: within [-1, 1]."""
    return (agent.reward_scale or 1.0 / scenario.max_abs_step_reward) / scenario.max_steps
