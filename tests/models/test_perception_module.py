"""PerceptionModule: masked losses, preference losses, metrics, training and checkpoints."""

from __future__ import annotations

import math

import lightning as L
import pytest
import torch
from omnideep.models.metrics import PerceptionMetrics, confusion_scores
from omnideep.models.perception import PerceptionNet
from omnideep.models.perception_module import (
    PerceptionModule,
    masked_cross_entropy,
    net_from_checkpoint,
    perception_losses,
    preference_loss,
)

from omnideep.classes import IGNORE

SIZE = 32
CAMERA = {"model": "unified", "width": SIZE, "height": SIZE, "cx": 15.5, "cy": 15.5, "fx": 10.2, "fy": 10.2,
          "xi": 0.85, "k1": 0.0, "k2": 0.0, "r_min": 3.0, "r_max": 15.5}


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _net(**kw) -> PerceptionNet:
    args = {"camera": CAMERA, "width": 4, "panorama_height": 16, "panorama_width": 32, "dropout": 0.0}
    args.update(kw)
    return PerceptionNet(**args)


def _batch(b: int = 2, bins: int = 32, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    yy, xx = torch.meshgrid(torch.arange(SIZE), torch.arange(SIZE), indexing="ij")
    r = torch.hypot(xx - 15.5, yy - 15.5)
    valid = ((r >= 3) & (r <= 15.5))[None].expand(b, -1, -1).clone()
    semantic = torch.where(r < 9, 0, torch.where(xx < 16, 1, 2))[None].expand(b, -1, -1).clone()
    semantic[~valid] = IGNORE
    freespace = torch.where(semantic == 0, 1, 0)
    freespace[semantic == IGNORE] = IGNORE
    door = torch.zeros(b, bins)
    door[:, 4:9] = 1
    state = torch.full((b, bins), IGNORE)
    state[:, 4:9] = 1
    return {
        "image": torch.rand(b, 3, SIZE, SIZE, generator=g) * 0.2 + (semantic == 0)[:, None] * 0.6,
        "valid": valid, "semantic": semantic, "freespace": freespace,
        "layout": torch.where(semantic == 0, 2, 0).masked_fill(semantic == IGNORE, IGNORE),
        "confidence": valid.float(), "place": torch.tensor([1] * b), "door": door, "door_state": state,
    }


def test_masked_cross_entropy_ignores_and_weights_pixels():
    logits = torch.zeros(1, 2, 1, 3)
    logits[0, 0, 0, 2] = 50.0  # a hopeless pixel, but unlabelled
    target = torch.tensor([[[0, 1, IGNORE]]])
    assert masked_cross_entropy(logits, target).item() == pytest.approx(math.log(2))
    weight = torch.tensor([[[1.0, 0.0, 1.0]]])
    logits[0, 1, 0, 1] = -50.0  # wrong but zero confidence
    assert masked_cross_entropy(logits, target, weight).item() == pytest.approx(math.log(2))
    valid = torch.tensor([[[False, True, True]]])
    assert masked_cross_entropy(logits, target, valid=valid).item() > 10
    with pytest.raises(ValueError, match="disagree"):
        masked_cross_entropy(logits, target[..., :2])


def test_preference_pairs_learn_only_from_their_two_classes():
    pairs = [(0, 1), (1, 0)]
    logits = torch.zeros(1, 2, 1, 3, requires_grad=True)
    target = torch.tensor([[[0, 1, 2]]])  # class 2 belongs to neither pair
    loss = preference_loss(logits, target, pairs)
    loss.backward()
    assert logits.grad[0, :, 0, 2].abs().sum() == 0
    assert logits.grad[0, 0, 0, 0] < 0 and logits.grad[0, 0, 0, 1] > 0  # r_01 up on class 0, down on 1
    assert logits.grad[0, 1, 0, 0] > 0 and logits.grad[0, 1, 0, 1] < 0


def test_every_output_gets_a_loss_and_door_bins_must_match():
    net = _net()
    out = net(_batch()["image"])
    losses = perception_losses(out, _batch())
    assert set(losses) == {"freespace", "semantic", "layout", "place", "door", "door_state", "freespace_pref", "semantic_pref"}
    assert all(torch.isfinite(v) for v in losses.values())
    with pytest.raises(ValueError, match="door_bins"):
        perception_losses(out, _batch(bins=16))


def test_metrics_of_perfect_outputs():
    batch = _batch()
    outputs = {
        "freespace": torch.nn.functional.one_hot(batch["freespace"].clamp(max=1), 2).movedim(-1, 1).float() * 10,
        "semantic": torch.nn.functional.one_hot(batch["semantic"].clamp(max=2), 3).movedim(-1, 1).float() * 10,
        "place": torch.nn.functional.one_hot(batch["place"], 4).float() * 10,
        "door": batch["door"] * 20 - 10,
        "door_state": torch.stack([torch.zeros(2, 32), torch.ones(2, 32) * 10], 1),
    }
    metrics = PerceptionMetrics(["freespace", "semantic", "place", "door"])
    metrics.update(outputs, batch)
    got = metrics.compute()
    assert got["freespace.fpr"] == 0 and got["freespace.tpr"] == 1
    assert got["semantic.pixel_accuracy"] == 1 and got["semantic.miou"] == 1
    assert got["place.accuracy"] == 1 and got["place.accuracy.corridor"] == 1
    assert got["door.ap"] == pytest.approx(1.0)
    assert got["rejection.softmax.error_at_0"] == 0


def test_confusion_scores_miou_skips_absent_classes():
    m = torch.tensor([[3, 1, 0], [0, 4, 0], [0, 0, 0]])
    s = confusion_scores(m, ["a", "b", "c"])
    assert s["pixel_accuracy"] == pytest.approx(7 / 8)
    assert s["miou"] == pytest.approx((3 / 4 + 4 / 5) / 2)
    assert math.isnan(s["iou.c"])


def test_training_lowers_the_loss_and_the_checkpoint_rebuilds_the_net(tmp_path):
    torch.manual_seed(0)
    module = PerceptionModule(_net(), lr=1e-2, scheduler="constant")
    batch = _batch()
    opt = module.configure_optimizers()
    first = module.training_step(batch, 0).item()
    for _ in range(15):
        opt.zero_grad()
        loss = module._losses(module.net(batch["image"]), batch)[0]
        loss.backward()
        opt.step()
    assert loss.item() < 0.7 * first

    trainer = L.Trainer(max_steps=1, accelerator="cpu", logger=False, enable_progress_bar=False,
                        enable_model_summary=False, default_root_dir=tmp_path, limit_val_batches=0)
    loader = torch.utils.data.DataLoader([0], batch_size=1, collate_fn=lambda _: _batch())
    trainer.fit(module, train_dataloaders=loader)
    path = tmp_path / "m.ckpt"
    trainer.save_checkpoint(path)
    net = net_from_checkpoint(path)
    module.net.eval()
    x = batch["image"]
    with torch.no_grad():
        a, b = module.net(x), net(x)
    assert all(torch.allclose(a[k], b[k]) for k in a)
    # the same weights for another camera: new warp grids, the learned weights unchanged
    other = dict(net.config["camera"], width=net.input_size[1] + 16, height=net.input_size[0] + 16,
                 cx=net.config["camera"]["cx"] + 8, cy=net.config["camera"]["cy"] + 8)
    moved = net_from_checkpoint(path, camera=other)
    assert moved.input_size == (other["height"], other["width"])
    same = {k: v for k, v in net.state_dict().items() if not k.startswith("frontend.")}
    assert all(torch.equal(v, moved.state_dict()[k]) for k, v in same.items())
    assert not torch.equal(net.state_dict()["frontend.to_omni.grid"], moved.state_dict()["frontend.to_omni.grid"])
    with pytest.raises(FileNotFoundError):
        net_from_checkpoint(tmp_path / "missing.ckpt")
    with pytest.raises(ValueError, match="loss_weights"):
        PerceptionModule(_net(), loss_weights={"sonar": 1.0})


def test_init_from_loads_the_shared_weights_and_keeps_new_modules(tmp_path):
    old = _net()
    ckpt = tmp_path / "old.ckpt"
    torch.save({"state_dict": {f"net.{k}": v for k, v in old.state_dict().items()}, "net_config": old.config}, ckpt)
    torch.manual_seed(1)
    new = _net(azimuth_encoding=True)
    mixer = {k: v.clone() for k, v in new.azimuth_mixer.state_dict().items()}
    module = PerceptionModule(new, init_from=str(ckpt))
    assert all(k.startswith("azimuth_mixer.") for k in module.init_report["new"]) and module.init_report["new"]
    torch.testing.assert_close(new.encoder.state_dict(), old.encoder.state_dict())
    torch.testing.assert_close(new.azimuth_mixer.state_dict(), mixer)  # not in the checkpoint: untouched
    with pytest.raises(ValueError, match="shape mismatch"):
        PerceptionModule(_net(width=8), init_from=str(ckpt))
