"""LightningModule that trains :class:`~omnideep.models.perception.PerceptionNet` on omni batches.

Losses (one per output the network has, weighted by ``loss_weights``, summed):

* pixel tasks (``freespace``, ``semantic``, ``layout``): cross entropy per pixel, weighted by the
  label ``confidence`` and masked where the target is ``IGNORE`` or outside the mirror annulus:
  ``sum(c * CE) / max(sum(c), 1)``;
* fuzzy pairwise preferences (``freespace_pref``, ``semantic_pref``, thesis ch. 3): channel
  ``(i, j)`` is a sigmoid trained with binary cross entropy on pixels labelled ``i`` (target 1)
  or ``j`` (target 0) only, confidence weighted, so a pair never sees other classes and
  ignorance can arise where neither was seen;
* ``place``: cross entropy per image; ``door``: binary cross entropy per azimuth bin with
  ``door_pos_weight`` on door bins; ``door_state``: cross entropy on door bins only.

Validation / test log the losses and :class:`~omnideep.models.metrics.PerceptionMetrics`
(``val/freespace.fpr``, ``val/semantic.miou``, ``val/rejection.conflict.error_at_0.2`` ...).
Checkpoints hold ``net_config`` (the network's constructor arguments) beside ``state_dict``, so
:func:`net_from_checkpoint` rebuilds the network from a checkpoint read with
``torch.load(weights_only=True)``, and the whole module loads with
``PerceptionModule.load_from_checkpoint(path, net=net_from_checkpoint(path), weights_only=True)``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

import lightning as L
import numpy as np
import torch
import torch.nn.functional as F
from lightning.pytorch.callbacks import BasePredictionWriter
from omnideep.models.metrics import PerceptionMetrics
from omnideep.models.perception import PerceptionNet

from omnideep.classes import IGNORE

__all__ = [
    "PerceptionModule",
    "net_from_checkpoint",
    "masked_cross_entropy",
    "preference_loss",
    "perception_losses",
    "LOSS_NAMES",
    "PredictionWriter",
]

#: Outputs that get a loss (``loss_weights`` keys).
LOSS_NAMES = ("freespace", "semantic", "layout", "place", "door", "door_state", "freespace_pref", "semantic_pref")


def masked_cross_entropy(
    logits: torch.Tensor, target: torch.Tensor, weight: torch.Tensor | None = None, *, valid: torch.Tensor | None = None
) -> torch.Tensor:
    """Mean cross entropy over labelled pixels, each weighted by ``weight``.

    Args:
        logits: ``(B, C, ...)``.
        target: ``(B, ...)`` int64 class ids or ``IGNORE``.
        weight: ``(B, ...)`` non-negative weights (label confidence); default 1.
        valid: ``(B, ...)`` bool; pixels outside are left out.

    Returns:
        ``sum(w * CE) / max(sum(w), 1)`` over pixels with a label (0 when there are none, with
        a gradient path so that DDP sees every parameter used).
    """
    if logits.shape[0] != target.shape[0] or logits.shape[2:] != target.shape[1:]:
        raise ValueError(f"logits (B, C, ...) {tuple(logits.shape)} and target (B, ...) {tuple(target.shape)} disagree")
    mask = target != IGNORE
    if valid is not None:
        mask = mask & valid
    w = mask.float() if weight is None else weight.float() * mask
    ce = F.cross_entropy(logits.float(), torch.where(mask, target, torch.zeros_like(target)), reduction="none")
    return (ce * w).sum() / w.sum().clamp_min(1.0)


def preference_loss(
    logits: torch.Tensor,
    target: torch.Tensor,
    pairs: list[tuple[int, int]],
    weight: torch.Tensor | None = None,
    *,
    valid: torch.Tensor | None = None,
) -> torch.Tensor:
    """Binary cross entropy of pairwise preference logits, each pair on its own two classes.

    Args:
        logits: ``(B, P, H, W)`` logits ``r_ij``, channel ``p`` for ``pairs[p] = (i, j)``.
        target: ``(B, H, W)`` class ids or ``IGNORE``.
        pairs: the ordered pairs (``itertools.permutations(range(m), 2)``).
        weight, valid: as :func:`masked_cross_entropy`.

    Returns:
        The mean over pairs of each pair's weighted mean BCE on pixels labelled ``i`` (target
        1) or ``j`` (target 0).
    """
    if logits.shape[1] != len(pairs):
        raise ValueError(f"preference logits have {logits.shape[1]} channels for {len(pairs)} pairs")
    base = torch.ones_like(target, dtype=torch.float32) if weight is None else weight.float()
    if valid is not None:
        base = base * valid
    losses = []
    for p, (i, j) in enumerate(pairs):
        w = base * ((target == i) | (target == j))
        bce = F.binary_cross_entropy_with_logits(logits[:, p].float(), (target == i).float(), reduction="none")
        losses.append((bce * w).sum() / w.sum().clamp_min(1.0))
    return torch.stack(losses).mean()


def perception_losses(
    outputs: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], *, door_pos_weight: float = 3.0
) -> dict[str, torch.Tensor]:
    """Loss of every output present in ``outputs`` (see the module docstring)."""
    from omnideep.models.heads import preference_pairs

    valid, confidence = batch["valid"], batch["confidence"]
    losses: dict[str, torch.Tensor] = {}
    for task in ("freespace", "semantic", "layout"):
        if task in outputs:
            losses[task] = masked_cross_entropy(outputs[task], batch[task], confidence, valid=valid)
        pref = f"{task}_pref"
        if pref in outputs:
            m = outputs[task].shape[1] if task in outputs else int(round((1 + math.sqrt(1 + 4 * outputs[pref].shape[1])) / 2))
            losses[pref] = preference_loss(outputs[pref], batch[task], preference_pairs(m), confidence, valid=valid)
    if "place" in outputs:
        losses["place"] = F.cross_entropy(outputs["place"].float(), batch["place"])
    if "door" in outputs:
        if outputs["door"].shape != batch["door"].shape:
            raise ValueError(
                f"door logits {tuple(outputs['door'].shape)} vs door targets {tuple(batch['door'].shape)}: "
                "data.door_bins must equal model.net.init_args.panorama_width"
            )
        pos = torch.tensor(door_pos_weight, device=outputs["door"].device)
        losses["door"] = F.binary_cross_entropy_with_logits(outputs["door"].float(), batch["door"], pos_weight=pos)
        losses["door_state"] = masked_cross_entropy(outputs["door_state"], batch["door_state"])
    return losses


class PerceptionModule(L.LightningModule):
    """Multi-task training of a perception network (see the module docstring).

    Args:
        net: the network (LightningCLI builds it from ``model.net`` class_path / init_args).
        lr: peak learning rate of AdamW (one-cycle schedule over the whole run).
        weight_decay: AdamW weight decay.
        loss_weights: weight per loss name (:data:`LOSS_NAMES`); missing names weigh 1.
        door_pos_weight: BCE weight of door bins (doors cover few azimuth bins).
        scheduler: ``"onecycle"`` or ``"constant"``.
        mc_dropout_samples: at test time, also score rejection by MC-dropout with this many
            dropout passes per batch (``0``: off; :mod:`omnideep.models.mc_dropout`).
        init_from: fine-tune: start from the network weights of this PerceptionModule
            checkpoint (``weights_only``; not the optimizer or schedule, unlike ``--ckpt_path``).
            Weights of modules the checkpoint lacks (e.g. a new ``azimuth_encoding`` block)
            keep their initialisation; any other mismatch is an error naming the keys.
    """

    def __init__(
        self,
        net: PerceptionNet,
        lr: float = 2e-3,
        weight_decay: float = 1e-4,
        loss_weights: dict[str, float] | None = None,
        door_pos_weight: float = 3.0,
        scheduler: Literal["onecycle", "constant"] = "onecycle",
        mc_dropout_samples: int = 0,
        init_from: str | None = None,
    ) -> None:
        super().__init__()
        unknown = sorted(set(loss_weights or {}) - set(LOSS_NAMES))
        if unknown:
            raise ValueError(f"model.loss_weights: unknown names {unknown} (known: {list(LOSS_NAMES)})")
        if scheduler not in ("onecycle", "constant"):
            raise ValueError(f"model.scheduler must be 'onecycle' or 'constant', got {scheduler!r}")
        if mc_dropout_samples < 0 or mc_dropout_samples == 1:
            raise ValueError(f"model.mc_dropout_samples must be 0 (off) or >= 2, got {mc_dropout_samples}")
        self.save_hyperparameters(ignore=["net"])
        self.net = net
        self.lr, self.weight_decay = lr, weight_decay
        self.loss_weights = {name: float((loss_weights or {}).get(name, 1.0)) for name in LOSS_NAMES}
        self.door_pos_weight, self.scheduler = door_pos_weight, scheduler
        if init_from:
            self.init_report = init_net_from_checkpoint(self.net, init_from)
        fuzzy = bool(net.config.get("fuzzy", False))
        self.val_metrics = PerceptionMetrics(net.tasks, fuzzy=fuzzy)
        self.mc_dropout_samples = int(mc_dropout_samples)
        self.test_metrics = PerceptionMetrics(net.tasks, fuzzy=fuzzy, mc_dropout=self.mc_dropout_samples > 0)

    def forward(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.net(image)

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """Store the network's constructor arguments beside the weights (``checkpoint["net_config"]``;
        not in ``hyper_parameters``, which LightningCLI parses back as its own options)."""
        checkpoint["net_config"] = dict(self.net.config)

    # -- checks --------------------------------------------------------------------------

    def setup(self, stage: str) -> None:
        """Check the data against the network: same camera, door bins = panorama width."""
        dm = getattr(self.trainer, "datamodule", None) if self._trainer is not None else None
        camera = getattr(dm, "camera", None)
        if camera is not None:
            mine, theirs = self.net.camera.to_dict(), camera.to_dict()
            if not _same_camera(mine, theirs):
                raise ValueError(
                    f"the data's camera {theirs} differs from model.net.init_args.camera {mine}: "
                    "put the dataset's manifest.json camera into the config"
                )
        bins = getattr(dm, "door_bins", None)
        if bins is not None and "door" in self.net.tasks and bins != self.net.config["panorama_width"]:
            raise ValueError(
                f"data.door_bins ({bins}) must equal model.net.init_args.panorama_width "
                f"({self.net.config['panorama_width']})"
            )

    # -- steps ---------------------------------------------------------------------------

    def _losses(self, outputs: dict[str, torch.Tensor], batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        losses = perception_losses(outputs, batch, door_pos_weight=self.door_pos_weight)
        total = sum(self.loss_weights[name] * value for name, value in losses.items())
        return total, losses

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        outputs = self.net(batch["image"])
        total, losses = self._losses(outputs, batch)
        n = batch["image"].shape[0]
        self.log("train/loss", total, prog_bar=True, on_step=True, on_epoch=True, batch_size=n)
        self.log_dict({f"train/loss.{k}": v for k, v in losses.items()}, batch_size=n)
        return total

    def _eval_step(
        self, batch: dict[str, torch.Tensor], prefix: str, metrics: PerceptionMetrics, *, mc_dropout: bool = False
    ) -> None:
        outputs = self.net(batch["image"])
        total, losses = self._losses(outputs, batch)
        n = batch["image"].shape[0]
        self.log(f"{prefix}/loss", total, prog_bar=True, batch_size=n, sync_dist=True)
        self.log_dict({f"{prefix}/loss.{k}": v for k, v in losses.items()}, batch_size=n, sync_dist=True)
        score = None
        if mc_dropout and "freespace" in self.net.tasks:
            from omnideep.models.mc_dropout import mc_dropout_entropy

            score = mc_dropout_entropy(self.net, batch["image"], samples=self.mc_dropout_samples)
        metrics.update(outputs, batch, mc_dropout=score)

    def _eval_end(self, prefix: str, metrics: PerceptionMetrics) -> None:
        values = metrics.compute()
        metrics.reset()
        finite = {f"{prefix}/{k}": v for k, v in values.items() if not math.isnan(v)}
        self.log_dict(finite, sync_dist=False)

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        self._eval_step(batch, "val", self.val_metrics)

    def on_validation_epoch_end(self) -> None:
        self._eval_end("val", self.val_metrics)

    def test_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        self._eval_step(batch, "test", self.test_metrics, mc_dropout=self.mc_dropout_samples > 0)

    def on_test_epoch_end(self) -> None:
        self._eval_end("test", self.test_metrics)

    def predict_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> dict[str, torch.Tensor]:
        """Class ids and probabilities: ``<task>`` (argmax), ``<task>_prob`` (softmax / sigmoid)."""
        outputs = self.net(batch["image"])
        out: dict[str, torch.Tensor] = {}
        for name, logits in outputs.items():
            if name in ("door",) or name.endswith("_pref"):
                out[f"{name}_prob"] = torch.sigmoid(logits)
            else:
                prob = torch.softmax(logits, 1)
                out[name] = prob.argmax(1)
                out[f"{name}_prob"] = prob
        return out

    def configure_optimizers(self) -> Any:
        optimizer = torch.optim.AdamW(self.parameters(), lr=self.lr, weight_decay=self.weight_decay)
        if self.scheduler == "constant":
            return optimizer
        steps = max(int(self.trainer.estimated_stepping_batches), 1)
        schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=self.lr, total_steps=steps, pct_start=0.15)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": schedule, "interval": "step"}}


class PredictionWriter(BasePredictionWriter):
    """Writes what ``omnideep predict`` returns, one ``.npz`` per batch (atomic writes).

    ``OUT/predictions-rank<R>-<batch>.npz`` holds, per output, class ids ``<task>`` (uint8,
    ``(B, H, W)`` or ``(B,)``) and probabilities ``<task>_prob`` (float16), in dataset order.

    Args:
        out_dir: folder for the files (created).
    """

    def __init__(self, out_dir: str = "runs/predictions") -> None:
        super().__init__(write_interval="batch")
        self.out_dir = Path(out_dir)

    def write_on_batch_end(self, trainer, pl_module, prediction, batch_indices, batch, batch_idx, dataloader_idx) -> None:
        import io

        from omnideep.io import atomic_write_bytes

        arrays = {
            name: value.detach().cpu().numpy().astype(np.float16 if name.endswith("_prob") else np.uint8)
            for name, value in prediction.items()
        }
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        path = self.out_dir / f"predictions-rank{trainer.global_rank}-{batch_idx:05d}.npz"
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, buffer.getvalue())


def _same_camera(a: dict[str, Any], b: dict[str, Any]) -> bool:
    if a.keys() != b.keys():
        return False
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, (int, float)) and isinstance(y, (int, float)):
            if not math.isclose(float(x), float(y), rel_tol=1e-6, abs_tol=1e-9):
                return False
        elif isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
            if len(x) != len(y) or not np.allclose(np.asarray(x, float), np.asarray(y, float), rtol=1e-6, atol=1e-9):
                return False
        elif x != y:
            return False
    return True


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """A Lightning checkpoint read with ``torch.load(weights_only=True)`` (never unpickles code)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: checkpoint not found")
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise ValueError(f"{path}: not a Lightning checkpoint (no 'state_dict')")
    if not isinstance(ckpt.get("net_config"), dict):
        raise ValueError(f"{path}: no 'net_config' entry (not written by PerceptionModule)")
    return ckpt


def init_net_from_checkpoint(net: PerceptionNet, path: str | Path) -> dict[str, list[str]]:
    """Load a checkpoint's network weights into ``net`` (fine-tuning), leaving parameters the
    checkpoint does not have at their initialisation.

    Returns:
        ``{"loaded": [...], "new": [...]}`` parameter / buffer names.

    Raises:
        ValueError: a checkpoint key the network does not have, or a shape mismatch (the
            message names the file and the keys).
    """
    ckpt = read_checkpoint(path)
    state = {k[len("net."):]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    ours = net.state_dict()
    unexpected = sorted(set(state) - set(ours))
    wrong = sorted(k for k in set(state) & set(ours) if tuple(state[k].shape) != tuple(ours[k].shape))
    if unexpected or wrong:
        raise ValueError(
            f"{path}: weights do not fit the network: unexpected {unexpected[:5]}, shape mismatch {wrong[:5]}"
        )
    net.load_state_dict(state, strict=False)
    return {"loaded": sorted(state), "new": sorted(set(ours) - set(state))}


def net_from_checkpoint(path: str | Path, *, camera: dict | None = None) -> PerceptionNet:
    """The trained :class:`PerceptionNet` of a :class:`PerceptionModule` checkpoint, in eval mode.

    Args:
        path: the checkpoint.
        camera: another omni camera (a ``camera_to_dict`` dict) to rebuild the network for:
            the learned weights work on the panorama, so only the front end's warp grids,
            which derive from the camera, are rebuilt (a different mirror, resolution or
            camera height, as in the ``shift`` split).

    Raises:
        FileNotFoundError / ValueError: missing file, not a PerceptionModule checkpoint, or
            weights that do not fit the stored network config (the message names the file).
    """
    ckpt = read_checkpoint(path)
    config = dict(ckpt["net_config"])
    if camera is not None:
        config["camera"] = dict(camera)
    net = PerceptionNet(**config)
    state = {k[len("net."):]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    if camera is not None:  # the warp grids are the new camera's, not the checkpoint's
        ours = net.state_dict()
        state.update({k: v for k, v in ours.items() if k.startswith("frontend.")})
    try:
        net.load_state_dict(state)
    except RuntimeError as err:
        raise ValueError(f"{path}: weights do not fit its net_config: {err}") from None
    return net.eval()
