"""MC-dropout (Gal & Ghahramani 2016): the uncertainty baseline of the rejection tables.

The network is run ``samples`` times with its dropout layers active (every other layer,
batch norm included, stays in eval mode); the per-pixel rejection score is the **predictive
entropy** of the mean free-space distribution over the samples, in nats:

    p̄ = (1/T) Σ_t softmax(f_t(x)),     H[p̄] = − Σ_c p̄_c log p̄_c.

The decision stays the deterministic network's (dropout off), so that a rejection table by
MC-dropout ranks the *same* errors as the max-softmax, entropy and fuzzy tables and only
the order of rejection differs.

* :func:`mc_dropout_entropy`: the score of a batch, a function;
* :class:`MCDropout`: a thin wrapper holding the network and the sample count.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch
from torch import nn

__all__ = ["MCDropout", "active_dropout", "mc_dropout_entropy"]

_DROPOUT = (nn.Dropout, nn.Dropout1d, nn.Dropout2d, nn.Dropout3d, nn.AlphaDropout)


@contextmanager
def active_dropout(net: nn.Module) -> Iterator[nn.Module]:
    """Eval mode everywhere except the dropout layers, restored on exit."""
    modes = {m: m.training for m in net.modules()}
    net.eval()
    count = 0
    for m in net.modules():
        if isinstance(m, _DROPOUT):
            m.train()
            count += 1
    try:
        if count == 0:
            raise ValueError("MC-dropout needs a network with dropout layers (none found)")
        yield net
    finally:
        for m, mode in modes.items():
            m.train(mode)


@torch.no_grad()
def mc_dropout_entropy(
    net: nn.Module, image: torch.Tensor, *, samples: int = 8, task: str = "freespace", seed: int = 0
) -> torch.Tensor:
    """Predictive entropy of the mean class distribution over ``samples`` dropout passes.

    Args:
        net: a perception network returning ``{task: (B, C, H, W) logits, ...}``.
        image: ``(B, 3, H, W)`` float RGB in ``[0, 1]``.
        samples: stochastic forward passes ``T`` (>= 2).
        task: the pixel output to score.
        seed: seed of the dropout masks (the score is reproducible).

    Returns:
        ``(B, H, W)`` float32 entropy in nats, in ``[0, log C]``.
    """
    if samples < 2:
        raise ValueError(f"MC-dropout needs samples >= 2, got {samples}")
    if image.ndim != 4 or image.shape[1] != 3:
        raise ValueError(f"image must have shape (B, 3, H, W), got {tuple(image.shape)}")
    state = torch.random.get_rng_state()
    torch.manual_seed(seed)
    try:
        with active_dropout(net):
            mean = None
            for _ in range(samples):
                out = net(image)
                if task not in out:
                    raise KeyError(f"the network has no {task!r} output (outputs: {sorted(out)})")
                p = torch.softmax(out[task].float(), 1)
                mean = p if mean is None else mean + p
    finally:
        torch.random.set_rng_state(state)
    mean = mean / samples
    return -(mean * torch.log(mean.clamp_min(1e-12))).sum(1)


class MCDropout(nn.Module):
    """``MCDropout(net, samples=T)(image) -> (B, H, W)`` predictive entropy (see the module)."""

    def __init__(self, net: nn.Module, *, samples: int = 8, task: str = "freespace", seed: int = 0) -> None:
        super().__init__()
        if samples < 2:
            raise ValueError(f"MC-dropout needs samples >= 2, got {samples}")
        self.net, self.samples, self.task, self.seed = net, int(samples), task, int(seed)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return mc_dropout_entropy(self.net, image, samples=self.samples, task=self.task, seed=self.seed)
