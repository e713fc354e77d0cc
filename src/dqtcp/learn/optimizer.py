"""Adam and gradient clipping for the learners' many small steps, at the cost of their kernels alone.

A default run takes thousands of gradient steps on a network of a few hundred kilobytes, so the Python
around each kernel is most of a step: ``torch.optim.Optimizer``'s hooks and profiler records, the
grouping of tensors by device, and the import of ``torch._dynamo`` that its first instance pulls in
(1-2 s, a tenth of a default paper-single run). :class:`Adam` calls the fused kernel
``torch.optim.Adam(fused=True)`` calls, in the same order, and keeps its ``state_dict`` format, so the
numbers are bit-identical and checkpoints of either load into the other.

Those kernels are torch's private API (tested here on torch 2.13). Where a torch lacks them, :class:`Adam`
steps through ``torch.optim.Adam`` itself and clipping through ``clip_grad_norm_``: the same checkpoints,
the cost of torch.optim (tests force this path), and numbers within rounding of the fused ones (its
foreach step rounds differently: weights 2e-6 apart after a short paper-single run).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch
from torch import nn

BETAS = (0.9, 0.999)
EPS = 1e-8
KERNELS = all(hasattr(torch, name) for name in ("_fused_adam_", "_foreach_add_", "_foreach_norm", "_foreach_mul_"))
"""Whether this torch has the private kernels the fast path calls; without them torch.optim steps."""


class Adam:
    """Adam (no weight decay, no amsgrad) over ``params``, one fused CPU kernel per step.

    Moments are made at a parameter's first step, as torch does, so a learner that only acts (a
    rollout worker, an evaluation) holds none. ``lr`` may be changed between steps.
    """

    def __init__(self, params: Iterable[nn.Parameter], lr: float) -> None:
        self.params = list(params)
        self.lr = lr
        self.state: dict[int, dict[str, torch.Tensor]] = {}
        self._torch = None if KERNELS else torch.optim.Adam(self.params, lr=lr, betas=BETAS, eps=EPS)

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self) -> None:
        """One Adam step on every parameter that has a gradient."""
        if self._torch is not None:
            self._torch.param_groups[0]["lr"] = self.lr
            self._torch.step()
            return
        params: list[torch.Tensor] = []
        grads: list[torch.Tensor] = []
        avgs: list[torch.Tensor] = []
        squares: list[torch.Tensor] = []
        steps: list[torch.Tensor] = []
        for i, p in enumerate(self.params):
            if p.grad is None:
                continue
            state = self.state.get(i)
            if state is None:
                state = self.state[i] = {
                    "step": torch.zeros((), dtype=torch.float32),
                    "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                    "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format),
                }
            params.append(p)
            grads.append(p.grad)
            avgs.append(state["exp_avg"])
            squares.append(state["exp_avg_sq"])
            steps.append(state["step"])
        if not params:
            return
        torch._foreach_add_(steps, 1)
        torch._fused_adam_(
            params,
            grads,
            avgs,
            squares,
            [],
            steps,
            amsgrad=False,
            lr=self.lr,
            beta1=BETAS[0],
            beta2=BETAS[1],
            weight_decay=0.0,
            eps=EPS,
            maximize=False,
            grad_scale=None,
            found_inf=None,
        )

    def state_dict(self) -> dict[str, Any]:
        """``torch.optim.Adam(fused=True)``'s format: tensors and plain containers."""
        if self._torch is not None:
            self._torch.param_groups[0]["lr"] = self.lr
            return self._torch.state_dict()
        group = {
            "lr": self.lr,
            "betas": BETAS,
            "eps": EPS,
            "weight_decay": 0,
            "amsgrad": False,
            "maximize": False,
            "foreach": None,
            "capturable": False,
            "differentiable": False,
            "fused": True,
            "decoupled_weight_decay": False,
            "params": list(range(len(self.params))),
        }
        return {"state": {i: dict(s) for i, s in self.state.items()}, "param_groups": [group]}

    def load_state_dict(self, saved: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict`, or a ``torch.optim.Adam``, saved for the same parameters."""
        groups = saved["param_groups"]
        if len(groups) != 1 or len(groups[0]["params"]) != len(self.params):
            sizes = [len(g["params"]) for g in groups]
            raise ValueError(f"optimizer state holds parameter groups of sizes {sizes}, expected [{len(self.params)}]")
        state: dict[int, dict[str, torch.Tensor]] = {}
        for key, entry in saved["state"].items():
            i = groups[0]["params"].index(key)
            p = self.params[i]
            for name in ("exp_avg", "exp_avg_sq"):
                if entry[name].shape != p.shape:
                    raise ValueError(
                        f"optimizer state {name} of parameter {i} has shape "
                        f"{tuple(entry[name].shape)}, expected {tuple(p.shape)}"
                    )
            state[i] = {
                "step": torch.as_tensor(entry["step"], dtype=torch.float32).clone(),
                "exp_avg": entry["exp_avg"].to(p.dtype).clone(),
                "exp_avg_sq": entry["exp_avg_sq"].to(p.dtype).clone(),
            }
        self.state = state
        self.lr = float(groups[0]["lr"])
        if self._torch is not None:
            self._torch.load_state_dict(saved)


@torch.no_grad()
def clip_grad_norm(params: Iterable[nn.Parameter], max_norm: float) -> None:
    """``torch.nn.utils.clip_grad_norm_`` on CPU tensors, with its operations and numbers, without
    its per-call grouping."""
    params = list(params)
    if not KERNELS:
        torch.nn.utils.clip_grad_norm_(params, max_norm)
        return
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return
    total = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
    torch._foreach_mul_(grads, torch.clamp(max_norm / (total + 1e-6), max=1.0))


def gradient_step(optimizer: Adam, loss: torch.Tensor, grad_clip: float) -> float:
    """Backpropagate ``loss``, clip the gradient's norm when ``grad_clip`` > 0, step; return the loss."""
    optimizer.zero_grad()
    loss.backward()
    if grad_clip > 0:
        clip_grad_norm(optimizer.params, grad_clip)
    optimizer.step()
    return float(loss.item())
