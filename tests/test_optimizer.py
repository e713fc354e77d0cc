"""The learners' Adam and clipping: torch's numbers and checkpoint format, without torch.optim's cost."""

import copy
import subprocess
import sys

import pytest
import torch

from dqtcp.learn.optimizer import Adam, clip_grad_norm


def _net() -> torch.nn.Module:
    torch.manual_seed(0)
    return torch.nn.Sequential(torch.nn.Linear(7, 16), torch.nn.ReLU(), torch.nn.Linear(16, 6))


def test_steps_are_torchs_fused_adam_with_clipping_bit_for_bit_and_checkpoints_swap():
    ours, theirs = _net(), _net()
    ours_opt = Adam(ours.parameters(), lr=1e-3)
    torch_opt = torch.optim.Adam(theirs.parameters(), lr=1e-3, fused=True)
    gen = torch.Generator().manual_seed(1)
    for t in range(60):
        x, y = torch.randn(32, 7, generator=gen), 10 * torch.randn(32, 6, generator=gen)
        if t == 30:
            ours_opt.lr = torch_opt.param_groups[0]["lr"] = 3e-4
        for net, opt in ((ours, ours_opt), (theirs, torch_opt)):
            opt.zero_grad()
            ((net(x) - y) ** 2).mean().backward()
            if net is ours:
                clip_grad_norm(ours.parameters(), 1.0)
            else:
                torch.nn.utils.clip_grad_norm_(theirs.parameters(), 1.0)
            opt.step()
    assert all(torch.equal(p, q) for p, q in zip(ours.parameters(), theirs.parameters()))
    saved = ours_opt.state_dict()
    assert saved["param_groups"] == torch_opt.state_dict()["param_groups"]
    restored = Adam(copy.deepcopy(theirs).parameters(), lr=1.0)
    restored.load_state_dict(torch_opt.state_dict())  # a checkpoint torch.optim wrote
    assert restored.lr == 3e-4 and all(
        torch.equal(restored.state[i]["exp_avg"], s["exp_avg"]) for i, s in saved["state"].items()
    )
    torch.optim.Adam(theirs.parameters(), lr=1e-3, fused=True).load_state_dict(saved)


def test_a_state_for_other_parameters_is_refused_by_name():
    net = _net()
    trained = Adam(net.parameters(), lr=1e-3)
    net(torch.ones(1, 7)).sum().backward()
    trained.step()
    other = torch.nn.Sequential(torch.nn.Linear(7, 8), torch.nn.ReLU(), torch.nn.Linear(8, 6))
    with pytest.raises(ValueError, match="exp_avg of parameter 0 has shape"):
        Adam(other.parameters(), lr=1e-3).load_state_dict(trained.state_dict())
    with pytest.raises(ValueError, match="parameter groups of sizes"):
        Adam(list(other.parameters())[:2], lr=1e-3).load_state_dict(trained.state_dict())


def test_training_never_imports_torch_dynamo():
    """torch.optim's first optimiser imports torch._dynamo: 1-2 s of a short run, which ours skips."""
    code = (
        "import sys\n"
        "from dqtcp import config\n"
        "from dqtcp.learn.train import train\n"
        "cfg = config.build(preset='paper-single', overrides=['train.episodes=24', 'train.learning_starts=64'])\n"
        "result = train(cfg, progress=False)\n"
        "assert result.learner.agents[0].updates > 0\n"
        "print('torch._dynamo' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out.stderr


def test_without_the_private_kernels_torch_optim_steps_and_checkpoints_still_swap(monkeypatch):
    """A torch without ``_fused_adam_`` and the foreach kernels gets torch.optim.Adam's own steps and
    clip_grad_norm_'s, with the same checkpoint format as the fast path."""
    from dqtcp.learn import optimizer

    monkeypatch.setattr(optimizer, "KERNELS", False)
    ours, theirs = _net(), _net()
    ours_opt = Adam(ours.parameters(), lr=1e-3)
    torch_opt = torch.optim.Adam(theirs.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(2)
    for t in range(20):
        x, y = torch.randn(16, 7, generator=gen), torch.randn(16, 6, generator=gen)
        if t == 10:
            ours_opt.lr = torch_opt.param_groups[0]["lr"] = 3e-4
        for net, opt in ((ours, ours_opt), (theirs, torch_opt)):
            opt.zero_grad()
            ((net(x) - y) ** 2).mean().backward()
            (clip_grad_norm if net is ours else torch.nn.utils.clip_grad_norm_)(net.parameters(), 1.0)
            opt.step()
    assert all(torch.equal(p, q) for p, q in zip(ours.parameters(), theirs.parameters()))
    saved = ours_opt.state_dict()
    assert saved["param_groups"][0]["lr"] == 3e-4
    monkeypatch.setattr(optimizer, "KERNELS", True)
    fast = Adam(copy.deepcopy(ours).parameters(), lr=1.0)
    fast.load_state_dict(saved)
    assert fast.lr == 3e-4 and torch.equal(fast.state[0]["exp_avg"], saved["state"][0]["exp_avg"])
