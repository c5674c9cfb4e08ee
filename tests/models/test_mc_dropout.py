"""MC-dropout: predictive entropy over dropout passes, the rejection baseline."""

from __future__ import annotations

import math

import pytest
import torch
from omnideep.models.mc_dropout import MCDropout, mc_dropout_entropy
from omnideep.models.metrics import PerceptionMetrics
from omnideep.models.perception import PerceptionNet
from omnideep.models.perception_module import PerceptionModule

SIZE = 32
CAMERA = {"model": "unified", "width": SIZE, "height": SIZE, "cx": 15.5, "cy": 15.5, "fx": 10.2, "fy": 10.2,
          "xi": 0.85, "k1": 0.0, "k2": 0.0, "r_min": 3.0, "r_max": 15.5}

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _net(dropout: float) -> PerceptionNet:
    torch.manual_seed(0)
    return PerceptionNet(camera=CAMERA, width=4, panorama_height=16, panorama_width=32, dropout=dropout,
                         tasks=("freespace",))


def _image() -> torch.Tensor:
    return torch.rand(2, 3, SIZE, SIZE, generator=torch.Generator().manual_seed(3))


def test_without_dropout_it_is_the_deterministic_entropy():
    net = _net(0.0)
    x = _image()
    net.eval()
    with torch.no_grad():
        p = torch.softmax(net(x)["freespace"], 1)
    expected = -(p * p.log()).sum(1)
    got = mc_dropout_entropy(net, x, samples=4)
    assert got.shape == (2, SIZE, SIZE)
    assert torch.allclose(got, expected, atol=1e-5)


def test_dropout_samples_differ_and_the_score_is_reproducible():
    net = _net(0.5)
    x = _image()
    net.train()  # the caller's mode must come back
    a = MCDropout(net, samples=6, seed=7)(x)
    b = MCDropout(net, samples=6, seed=7)(x)
    assert net.training and all(m.training for m in net.modules())
    assert torch.equal(a, b)
    assert float(a.min()) >= 0.0 and float(a.max()) <= math.log(2) + 1e-6
    net.eval()
    with torch.no_grad():
        p = torch.softmax(net(x)["freespace"], 1)
    deterministic = -(p * p.log()).sum(1)
    assert not torch.allclose(a, deterministic, atol=1e-4)  # dropout changed the predictions


def test_bad_sample_counts_are_refused():
    with pytest.raises(ValueError, match="samples >= 2"):
        mc_dropout_entropy(_net(0.1), _image(), samples=1)
    with pytest.raises(ValueError, match="mc_dropout_samples"):
        PerceptionModule(_net(0.1), mc_dropout_samples=1)


def test_metrics_table_has_the_mc_dropout_and_entropy_rows():
    net = _net(0.3)
    x = _image()
    batch = {
        "image": x,
        "valid": torch.ones(2, SIZE, SIZE, dtype=torch.bool),
        "freespace": (torch.rand(2, SIZE, SIZE, generator=torch.Generator().manual_seed(1)) > 0.5).long(),
    }
    metrics = PerceptionMetrics(["freespace"], mc_dropout=True)
    net.eval()
    with torch.no_grad():
        out = net(x)
    with pytest.raises(ValueError, match="mc_dropout score"):
        metrics.update(out, batch)
    metrics.update(out, batch, mc_dropout=mc_dropout_entropy(net, x, samples=3))
    got = metrics.compute()
    for name in ("softmax", "entropy", "mc_dropout"):
        assert 0.0 <= got[f"rejection.{name}.error_at_0.2"] <= 1.0
        assert got[f"rejection.{name}.error_at_0"] == pytest.approx(got["rejection.softmax.error_at_0"])
