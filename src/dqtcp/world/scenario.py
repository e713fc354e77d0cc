"""The scenario: every setting of the world (docs/semantics.md), the paper's presets, and their checks."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from functools import cached_property
from typing import Any, Literal

from dqtcp import settings
from dqtcp.errors import ConfigError
from dqtcp.settings import check_choices, require, setting

Cell = tuple[int, int]


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A target k-coverage world: grid, UAVs, targets, sensing, rewards and episode length.

    Every field has a default (the paper's Table II); a scenario is checked as a whole when built, so
    an invalid one never reaches the engine.
    """

    width: int = setting(20, "grid width W in cells (one cell = 1 m)")
    height: int = setting(20, "grid height H in cells")
    n_uavs: int = setting(1, "number of UAVs n")
    n_targets: int = setting(5, "number of targets m (taken from `targets` when it is given)")
    radius: float = setting(4.0, "sensing radius R in cells: a UAV covers a target at distance <= R")
    k: int = setting(1, "coverage degree k: a target is k-covered when >= k sensing UAVs cover it")
    reward_k: float = setting(20.0, "reward per target with coverage degree >= k")
    reward_partial: float = setting(10.0, "reward per target covered by at least one but fewer than k UAVs")
    penalty_uncovered: float = setting(-10.0, "reward per target that no sensing UAV covers")
    base: Cell | None = setting(None, "base cell [x, y] where UAVs start; default the centre [W//2, H//2]")
    layout: Literal["fixed", "random", "explicit"] = setting(
        "fixed", "targets: 'fixed' (drawn once from `seed`), 'random' (new at each reset) or 'explicit'"
    )
    targets: tuple[Cell, ...] = setting((), "explicit target cells [[x, y], ...] (layout 'explicit')")
    sensing: Literal["scan", "always"] = setting(
        "scan", "'scan': only a UAV that chose scan senses; 'always': every UAV senses every step"
    )
    max_steps: int = setting(30, "steps per episode before truncation")
    terminate_on_full_coverage: bool = setting(False, "end the episode once every target is k-covered")
    credit: Literal["team", "difference"] = setting(
        "team", "per-UAV reward: the team reward, or the difference reward (team minus team without it)"
    )
    objective: Literal["reward", "k_coverage"] = setting(
        "reward",
        "what each UAV's own reward pays for: 'reward' (the team reward terms) or 'k_coverage' (each k-covered "
        "target also earns k_bonus, more than all partial coverage can, so one more k-covered target always "
        "pays more: the placement oracle's k-coverage objective); the team reward and every reported return "
        "stay in the reward terms",
    )
    seed: int = setting(0, "seed of the fixed layout")
    battery: float = setting(
        0.0,
        "battery capacity of each UAV in energy units (0 = no energy model: the paper's world); a UAV whose "
        "battery is empty can no longer act or sense, and is lost unless it is on a charging cell",
    )
    cost_move: float = setting(1.0, "energy a move costs (with a battery)")
    cost_stay: float = setting(
        0.9, "energy hovering in place costs: a rotorcraft pays to stay up (landed on a charger: 0)"
    )
    cost_scan: float = setting(1.0, "energy a scan costs: hovering plus the sensor")
    recharge: float = setting(5.0, "energy a UAV on a charging cell gains per step, up to the capacity")
    chargers: tuple[Cell, ...] = setting((), "charging cells [[x, y], ...] (default: the base cell)")
    energy_cost: float = setting(
        0.0, "reward taken per unit of energy spent (>= 0), so agents weigh coverage against it"
    )
    penalty_lost: float = setting(0.0, "reward (<= 0) at the step a UAV is lost: its battery empty off a charging cell")
    no_fly: tuple[Cell, ...] = setting((), "no-fly cells [[x, y], ...]: moves into them are blocked like walls")
    no_fly_rects: tuple[tuple[int, int, int, int], ...] = setting(
        (), "no-fly rectangles [[x0, y0, x1, y1], ...], corners included; targets inside are watched from outside"
    )
    observation: Literal["vector", "grid"] = setting(
        "vector",
        "each UAV's observation: 'vector' (offsets and flags, for an MLP) or 'grid' (image-like "
        "planes: own cell, other UAVs, targets, their coverage, own sensor footprint, time left; for a CNN)",
    )
    observe_nearest: int = setting(
        0,
        "vector observation of large teams: 0 shows every other UAV and every target in index order; K > 0 "
        "shows only the K nearest other UAVs and the K nearest targets, nearest first, so its size grows as "
        "n K rather than n (n + m) (ranking them still takes time in n^2)",
    )
    holdout: float = setting(
        0.05,
        "share of all target layouts reserved for held-out evaluation (dqtcp evaluate --layouts heldout); "
        "layout 'random' never meets them in training",
    )

    def __post_init__(self) -> None:
        check_choices(self)
        require(2 <= self.width <= 4096, "width", f"must be an integer in [2, 4096], got {self.width}")
        require(2 <= self.height <= 4096, "height", f"must be an integer in [2, 4096], got {self.height}")
        cells = self.width * self.height
        require(
            1 <= self.n_uavs <= min(1024, cells - 1),
            "n_uavs",
            f"must be in [1, {min(1024, cells - 1)}], got {self.n_uavs}",
        )
        free = cells - self.n_uavs
        require(
            1 <= self.n_targets <= free,
            "n_targets",
            f"must be in [1, {free}] (cells left free by the UAVs' start cells), got {self.n_targets}",
        )
        require(
            math.isfinite(self.radius) and self.radius > 0, "radius", f"must be a finite number > 0, got {self.radius}"
        )
        require(1 <= self.k <= self.n_uavs, "k", f"must be in [1, n_uavs={self.n_uavs}], got {self.k}")
        for key in ("reward_k", "reward_partial", "penalty_uncovered"):
            value = getattr(self, key)
            require(math.isfinite(value), key, f"must be a finite number, got {value}")
        require(0 <= self.holdout <= 0.5, "holdout", f"must be in [0, 0.5], got {self.holdout}")
        require(1 <= self.max_steps <= 100_000, "max_steps", f"must be in [1, 100000], got {self.max_steps}")
        require(
            0 <= self.observe_nearest <= 1024, "observe_nearest", f"must be in [0, 1024], got {self.observe_nearest}"
        )
        require(
            not (self.observe_nearest and self.observation == "grid"),
            "observe_nearest",
            "applies to the vector observation; the grid observation shows every UAV and target",
        )
        if self.base is not None:
            require(
                self.in_grid(self.base),
                "base",
                f"must lie in the grid [0, {self.width - 1}] x [0, {self.height - 1}], got {list(self.base)}",
            )
        if self.layout == "explicit":
            self._check_targets()
        else:
            require(not self.targets, "targets", "explicit targets need layout = 'explicit'")
        self._check_energy()
        # Start cells are computed here so that an impossible start fails at construction.
        require(len(self.start_cells) == self.n_uavs, "n_uavs", "too many UAVs for the grid")

    def _check_energy(self) -> None:
        require(
            math.isfinite(self.battery) and self.battery >= 0, "battery", f"must be a number >= 0, got {self.battery}"
        )
        for key in ("cost_move", "cost_stay", "cost_scan", "recharge", "energy_cost"):
            value = getattr(self, key)
            require(math.isfinite(value) and value >= 0, key, f"must be a finite number >= 0, got {value}")
        require(
            math.isfinite(self.penalty_lost) and self.penalty_lost <= 0,
            "penalty_lost",
            f"must be a finite number <= 0, got {self.penalty_lost}",
        )
        for i, (x0, y0, x1, y1) in enumerate(self.no_fly_rects):
            require(
                self.in_grid((x0, y0)) and self.in_grid((x1, y1)) and x0 <= x1 and y0 <= y1,
                f"no_fly_rects[{i}]",
                f"[{x0}, {y0}, {x1}, {y1}] must be corners [x0, y0, x1, y1] in the grid with x0 <= x1, y0 <= y1",
            )
        for i, cell in enumerate(self.no_fly):
            require(self.in_grid(cell), f"no_fly[{i}]", f"{list(cell)} lies outside the grid")
        require(not self.is_no_fly(self.base_cell), "base", f"{list(self.base_cell)} lies in a no-fly zone")
        for i, cell in enumerate(self.chargers):
            require(self.in_grid(cell), f"chargers[{i}]", f"{list(cell)} lies outside the grid")
            require(not self.is_no_fly(cell), f"chargers[{i}]", f"{list(cell)} lies in a no-fly zone")

    @property
    def energy(self) -> bool:
        """Whether UAVs have batteries."""
        return self.battery > 0

    @cached_property
    def no_fly_mask(self) -> Any:
        """(W, H) bool array of the no-fly cells, or None when there are none."""
        if not self.no_fly and not self.no_fly_rects:
            return None
        import numpy as np

        mask = np.zeros((self.width, self.height), dtype=bool)
        for x, y in self.no_fly:
            mask[x, y] = True
        for x0, y0, x1, y1 in self.no_fly_rects:
            mask[x0 : x1 + 1, y0 : y1 + 1] = True
        return mask

    def is_no_fly(self, cell: Cell) -> bool:
        """Whether ``cell`` lies in a no-fly zone."""
        mask = self.no_fly_mask
        return mask is not None and bool(mask[cell[0], cell[1]])

    @property
    def charger_cells(self) -> tuple[Cell, ...]:
        """The charging cells: ``chargers``, or the base."""
        return self.chargers or (self.base_cell,)

    def _check_targets(self) -> None:
        require(len(self.targets) > 0, "targets", "layout 'explicit' needs a non-empty list of target cells")
        require(
            len(self.targets) == self.n_targets,
            "n_targets",
            f"is {self.n_targets} but {len(self.targets)} targets are listed",
        )
        starts = set(self.start_cells)
        seen: set[Cell] = set()
        for i, cell in enumerate(self.targets):
            require(
                self.in_grid(cell),
                f"targets[{i}]",
                f"{list(cell)} lies outside the grid [0, {self.width - 1}] x [0, {self.height - 1}]",
            )
            require(cell not in seen, f"targets[{i}]", f"{list(cell)} is listed twice; targets lie on distinct cells")
            require(cell not in starts, f"targets[{i}]", f"{list(cell)} is a UAV start cell; no target may lie on one")
            seen.add(cell)

    def in_grid(self, cell: Cell) -> bool:
        """Whether ``cell`` lies inside the grid."""
        return 0 <= cell[0] < self.width and 0 <= cell[1] < self.height

    @property
    def base_cell(self) -> Cell:
        """The base: ``base`` if set, else the grid's centre."""
        return self.base if self.base is not None else (self.width // 2, self.height // 2)

    @cached_property
    def start_cells(self) -> tuple[Cell, ...]:
        """Start cells: the base, then the nearest cells (Chebyshev, then Manhattan), ties by y then x."""
        bx, by = self.base_cell
        reach = 0
        while True:
            square = [
                (x, y)
                for x in range(bx - reach, bx + reach + 1)
                for y in range(by - reach, by + reach + 1)
                if self.in_grid((x, y)) and not self.is_no_fly((x, y))
            ]
            if len(square) >= self.n_uavs or reach > max(self.width, self.height):
                break
            reach += 1

        def order(c: Cell) -> tuple[int, int, int, int]:
            dx, dy = abs(c[0] - bx), abs(c[1] - by)
            return (max(dx, dy), dx + dy, c[1], c[0])

        return tuple(sorted(square, key=order)[: self.n_uavs])

    @property
    def no_coverage_return(self) -> float:
        """R0 of docs/semantics.md: the return of never sensing anything."""
        return self.n_targets * self.max_steps * self.penalty_uncovered

    @property
    def k_bonus(self) -> float:
        """The extra per-UAV reward of a k-covered target under objective 'k_coverage' (0 under 'reward'):
        one more than the widest spread the reward terms of all m targets can take, so a step with more
        targets k-covered always earns more, whatever the rest."""
        if self.objective != "k_coverage":
            return 0.0
        terms = (self.reward_k, self.reward_partial, self.penalty_uncovered)
        return self.n_targets * (max(terms) - min(terms)) + 1.0

    @property
    def max_abs_step_reward(self) -> float:
        """The largest magnitude a UAV's reward of one step can take (for internal reward scaling)."""
        terms = (abs(self.reward_k) + self.k_bonus, abs(self.reward_partial), abs(self.penalty_uncovered), 1e-9)
        return self.n_targets * max(terms)

    def check_mirrorable(self, key: str = "agent.augment") -> None:
        """Refuse the mirror images of observations (``agent.augment``, ``agent.symmetric_play``) where
        an image would not be one of this world's: with no-fly zones that the vector observation does
        not show."""
        require(
            not (self.observation == "vector" and self.no_fly_mask is not None),
            key,
            "no-fly zones are not in the vector observation, so a mirrored observation would not be one of "
            "this world's; use the grid observation, which shows them",
        )

    def replace(self, **changes: Any) -> Scenario:
        """A copy with ``changes`` applied and checked."""
        return from_mapping(changes, base=self)


def from_mapping(data: Mapping[str, Any], base: Scenario | None = None, section: str = "") -> Scenario:
    """Build a scenario from plain data; listing `targets` implies layout 'explicit' and their count."""
    data = dict(data)
    if data.get("targets"):
        data.setdefault("layout", "explicit")
        if isinstance(data["targets"], list | tuple):
            data.setdefault("n_targets", len(data["targets"]))
    elif "layout" in data and data["layout"] != "explicit" and base is not None and base.targets:
        data.setdefault("targets", ())
    return settings.from_mapping(Scenario, data, section=section, base=base)


PRESETS: dict[str, Scenario] = {
    "paper-single": Scenario(
        n_uavs=1,
        k=1,
        layout="explicit",
        targets=((9, 6), (1, 0), (16, 0), (8, 6), (15, 4)),
        base=(10, 10),
    ),
    "paper-kcov": Scenario(
        n_uavs=4,
        k=2,
        layout="explicit",
        targets=((10, 4), (4, 8), (1, 11), (5, 12), (6, 9)),
        base=(10, 10),
    ),
}

PRESETS["energy-single"] = PRESETS["paper-single"].replace(
    max_steps=120, battery=40.0, recharge=10.0, energy_cost=0.5, penalty_lost=-500.0, no_fly_rects=((9, 8, 13, 8),)
)
PRESETS["energy-kcov"] = PRESETS["paper-kcov"].replace(
    max_steps=120,
    battery=80.0,
    recharge=20.0,
    chargers=PRESETS["paper-kcov"].start_cells,
    energy_cost=0.5,
    penalty_lost=-500.0,
    credit="difference",
)

PRESET_NOTES: dict[str, str] = {
    "paper-single": "the paper's Fig. 5: one UAV, k = 1, optimum 660 at the one cell covering three targets",
    "paper-kcov": "the paper's Fig. 6: four UAVs, k = 2, all five targets 2-coverable (100 per step)",
    "energy-single": "paper-single with a 40-unit battery, recharging at the base, a wall of no-fly cells "
    "and an energy cost over 120 steps",
    "energy-kcov": "paper-kcov with 80-unit batteries (one recharge each in 120 steps), four charging cells "
    "at the base and an energy cost",
}


def preset(name: str) -> Scenario:
    """The preset scenario ``name`` (see :data:`PRESETS`)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError("preset", f"unknown preset {name!r}; presets are: {', '.join(PRESETS)}") from None
