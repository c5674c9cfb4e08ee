"""Pixel <-> ``grid_sample`` coordinates and the one image-resampling call every warp uses.

Pixel convention (docs/CONVENTIONS.md): ``(u, v)`` = (column, row), origin at the centre of
the top-left pixel, so a ``W x H`` image spans ``u`` in ``[-0.5, W - 0.5]``. Sampling uses
:func:`torch.nn.functional.grid_sample` with ``align_corners=False``, whose normalised
coordinates are::

    x_n = (2 u + 1) / W - 1,        y_n = (2 v + 1) / H - 1

so pixel centres map exactly and ``x_n = -1 / +1`` are the outer edges of the border pixels.

Why not :func:`kornia.geometry.transform.remap`: it normalises *pixel* maps with the
``align_corners=True`` formula (``x_n = 2 u / (W - 1) - 1``) but resolves its default
``align_corners=None`` to ``False`` for ``grid_sample`` (kornia issue #4504), so an identity map
resamples the image (max error 0.72 on a random 5 x 7 image with kornia 0.9.2). With
``align_corners=True`` it is correct and samples the same bilinear values as :func:`remap` here
(bilinear interpolation with zero padding is the same function of pixel position under both
conventions; ``tests/geometry/test_sampling.py`` checks this), but we keep one convention
project-wide and call ``grid_sample`` directly: one op, the same in torch and ONNX
(``GridSample``, opset >= 16, ``align_corners=0``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from omnideep.geometry.camera import check_last_dim

__all__ = ["GridWarp", "check_image", "normalized_to_pixels", "pixels_to_normalized", "remap"]


def pixels_to_normalized(pixels: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Pixel coordinates ``(..., 2)`` as ``(u, v)`` to ``grid_sample`` coordinates (``align_corners=False``).

    Args:
        pixels: ``(..., 2)`` pixel coordinates of an image of ``height x width`` pixels.
        height, width: size of the image that will be sampled, pixels.

    Returns:
        ``(..., 2)`` normalised coordinates ``((2 u + 1) / W - 1, (2 v + 1) / H - 1)``.
    """
    check_last_dim(pixels, 2, "pixels")
    _check_size(height, width)
    u = (2.0 * pixels[..., 0] + 1.0) / width - 1.0
    v = (2.0 * pixels[..., 1] + 1.0) / height - 1.0
    return torch.stack([u, v], dim=-1)


def normalized_to_pixels(coords: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Inverse of :func:`pixels_to_normalized`: ``(..., 2)`` normalised -> pixel ``(u, v)``."""
    check_last_dim(coords, 2, "coords")
    _check_size(height, width)
    u = ((coords[..., 0] + 1.0) * width - 1.0) / 2.0
    v = ((coords[..., 1] + 1.0) * height - 1.0) / 2.0
    return torch.stack([u, v], dim=-1)


def check_image(
    image: torch.Tensor, name: str = "image", *, size: tuple[int, int] | None = None
) -> None:
    """Raise unless ``image`` is a ``(B, C, H, W)`` floating tensor (with ``(H, W) == size`` if given).

    The error names ``name`` and shows the expected and the actual shape.
    """
    if not isinstance(image, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(image).__name__}")
    expected = "(B, C, H, W)" if size is None else f"(B, C, {size[0]}, {size[1]})"
    if image.ndim != 4 or (size is not None and tuple(image.shape[-2:]) != tuple(size)):
        raise ValueError(f"{name} must have shape {expected}, got {tuple(image.shape)}")
    if not image.is_floating_point():
        raise TypeError(f"{name} must be a floating tensor, got dtype {image.dtype}")


def remap(
    image: torch.Tensor,
    map_uv: torch.Tensor,
    valid: torch.Tensor | None = None,
    *,
    wrap_columns: bool = False,
) -> torch.Tensor:
    """Sample ``image`` bilinearly at the pixel positions ``map_uv`` (zeros outside the image).

    ``out[b, :, i, j] = image[b, :, v, u]`` with ``(u, v) = map_uv[b, i, j]`` in pixels, then
    ``out`` is zeroed where ``valid`` is false. Differentiable with respect to ``image`` and
    ``map_uv``.

    Args:
        image: ``(B, C, H, W)`` floating image.
        map_uv: ``(B, Ho, Wo, 2)`` or ``(1, Ho, Wo, 2)`` (shared by the batch) or ``(Ho, Wo, 2)``
            pixel coordinates ``(u, v)`` in ``image`` to sample for each output pixel.
        valid: optional ``(B | 1, Ho, Wo)`` or ``(Ho, Wo)`` mask (bool or float); output pixels
            where it is false (0) are set to 0.
        wrap_columns: treat columns as periodic (a panorama's azimuth): a sample between the last
            and the first column blends the two instead of the zero padding. ``u`` must then lie
            in ``[-1, W]``.

    Returns:
        ``(B, C, Ho, Wo)`` sampled image, dtype of ``image``.

    Raises:
        ValueError: naming the argument whose shape is wrong, with expected and actual shapes.
    """
    check_image(image, "image")
    batch, _, height, width = image.shape
    map_uv = _batched(map_uv, "map_uv", batch, extra=(2,))
    out_size = tuple(map_uv.shape[1:3])
    if valid is not None:
        shape = tuple(valid.shape) if isinstance(valid, torch.Tensor) else None
        valid = _batched(valid, "valid", batch, extra=())
        if tuple(valid.shape[1:]) != out_size:
            raise ValueError(
                f"valid must have shape {_batch_shapes(batch, *out_size)} to match map_uv, got {shape}"
            )
    grid = _grid_of_map(map_uv, height, width, wrap_columns=wrap_columns).to(image.dtype)
    return _sample(image, grid, valid, wrap_columns=wrap_columns)


def _grid_of_map(
    map_uv: torch.Tensor, height: int, width: int, *, wrap_columns: bool
) -> torch.Tensor:
    """``grid_sample`` coordinates of pixel positions, for the (circularly padded) image."""
    if wrap_columns:
        # One column of circular padding on each side (see _sample): positions shift by one column.
        map_uv = map_uv + torch.tensor([1.0, 0.0], dtype=map_uv.dtype, device=map_uv.device)
        width = width + 2
    return pixels_to_normalized(map_uv, height, width)


def _sample(
    image: torch.Tensor, grid: torch.Tensor, valid: torch.Tensor | None, *, wrap_columns: bool
) -> torch.Tensor:
    """``grid_sample`` (bilinear, zeros, ``align_corners=False``) of checked inputs, then the mask."""
    if wrap_columns:
        image = torch.cat([image[..., -1:], image, image[..., :1]], dim=-1)
    batch = image.shape[0]
    if grid.ndim == 3:
        grid = grid.unsqueeze(0)
    if grid.shape[0] != batch:
        grid = grid.expand(batch, -1, -1, -1)
    out = F.grid_sample(image, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    if valid is not None:
        mask = valid.unsqueeze(-3) if valid.ndim == 3 else valid
        out = out * mask.to(out.dtype)
    return out


def _batched(x: torch.Tensor, name: str, batch: int, *, extra: tuple[int, ...]) -> torch.Tensor:
    """``x`` as ``(B | 1, Ho, Wo, *extra)``; a missing batch axis is added."""
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    ndim = 3 + len(extra)
    shape = tuple(x.shape)
    if x.ndim == ndim - 1:
        x = x.unsqueeze(0)
    if x.ndim != ndim or tuple(x.shape[3:]) != extra or x.shape[0] not in (1, batch):
        raise ValueError(
            f"{name} must have shape {_batch_shapes(batch, 'Ho', 'Wo', extra)}, got {shape}"
        )
    return x


def _batch_shapes(batch: int, rows: object, cols: object, extra: tuple[int, ...] = ()) -> str:
    """The accepted shapes of a per-output-pixel argument, for error messages."""
    tail = "".join(f", {n}" for n in extra)
    leads = [f"({batch}, ", "(1, ", "("] if batch != 1 else ["(1, ", "("]
    shapes = [f"{lead}{rows}, {cols}{tail})" for lead in leads]
    return ", ".join(shapes[:-1]) + " or " + shapes[-1]


def _check_size(height: int, width: int) -> None:
    if int(height) <= 0 or int(width) <= 0:
        raise ValueError(f"image size must be positive, got height={height}, width={width}")


class GridWarp(torch.nn.Module):
    """A fixed resampling ``(B, C, H, W) -> (B, C, Ho, Wo)`` given by a pixel map and a mask.

    The warps of :mod:`omnideep.geometry.panorama` and :mod:`omnideep.geometry.birdseye` are
    this module with the map their grid function builds. Grid and mask are persistent buffers, so
    they travel with ``state_dict`` and ``.to(device)`` and are constants in an ONNX export.

    Args:
        map_uv: ``(Ho, Wo, 2)`` pixel coordinates ``(u, v)`` in the input image to sample;
            entries where ``valid`` is false are ignored (their output is 0).
        valid: ``(Ho, Wo)`` bool mask of output pixels that have a source.
        input_size: ``(H, W)`` of the images :meth:`forward` accepts.
        wrap_columns: the input's columns are periodic (a panorama), see :func:`remap`.

    ONNX: exports as one ``GridSample`` (opset >= 16) and a ``Mul`` by the mask. Parity with
    torch is limited by float32 positions inside ``GridSample`` (its unnormalised coordinate has
    an ulp of ~6e-5 px near column 768): measured max abs difference on uniform-random images
    1e-7 to 4e-6 for inputs up to 256 px wide, 1.9e-5 for a 768-px-wide panorama input.

    Buffers:
        grid: ``(Ho, Wo, 2)`` float32 ``grid_sample`` coordinates of ``map_uv`` (normalised for
            the input, circularly padded by one column each side if ``wrap_columns``).
        valid: ``(Ho, Wo)`` bool.
    """

    grid: torch.Tensor
    valid: torch.Tensor

    def __init__(
        self,
        map_uv: torch.Tensor,
        valid: torch.Tensor,
        *,
        input_size: tuple[int, int],
        wrap_columns: bool = False,
    ) -> None:
        super().__init__()
        if not isinstance(map_uv, torch.Tensor) or map_uv.ndim != 3 or map_uv.shape[-1] != 2:
            shape = (
                tuple(map_uv.shape) if isinstance(map_uv, torch.Tensor) else type(map_uv).__name__
            )
            raise ValueError(f"map_uv must have shape (Ho, Wo, 2), got {shape}")
        if not isinstance(valid, torch.Tensor) or tuple(valid.shape) != tuple(map_uv.shape[:2]):
            shape = tuple(valid.shape) if isinstance(valid, torch.Tensor) else type(valid).__name__
            raise ValueError(
                f"valid must have shape ({map_uv.shape[0]}, {map_uv.shape[1]}) to match map_uv, got {shape}"
            )
        _check_size(*input_size)
        self.input_size = (int(input_size[0]), int(input_size[1]))
        self.wrap_columns = bool(wrap_columns)
        map_uv = map_uv.detach().to(torch.float64)
        valid = valid.detach().to(torch.bool) & torch.isfinite(map_uv).all(dim=-1)
        # Invalid entries get a finite position outside the image (their output is masked anyway).
        map_uv = torch.where(valid.unsqueeze(-1), map_uv, torch.full_like(map_uv, -2.0))
        # Normalised once, in float64, then stored as float32: torch and an ONNX export sample
        # the very same constants, and no normalisation runs at inference.
        grid = _grid_of_map(map_uv, *self.input_size, wrap_columns=self.wrap_columns)
        self.register_buffer("grid", grid.to(torch.float32).contiguous(), persistent=True)
        self.register_buffer("valid", valid.contiguous(), persistent=True)

    @property
    def map_uv(self) -> torch.Tensor:
        """``(Ho, Wo, 2)`` pixel positions ``(u, v)`` in the input that the warp samples."""
        height, width = self.input_size
        if self.wrap_columns:
            uv = normalized_to_pixels(self.grid.double(), height, width + 2)
            return (uv - torch.tensor([1.0, 0.0], dtype=uv.dtype, device=uv.device)).float()
        return normalized_to_pixels(self.grid.double(), height, width).float()

    @property
    def output_size(self) -> tuple[int, int]:
        """``(Ho, Wo)`` of the warped image."""
        return int(self.grid.shape[0]), int(self.grid.shape[1])

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """Warp ``image (B, C, H, W)`` (``(H, W) = input_size``) to ``(B, C, Ho, Wo)``."""
        check_image(image, f"{type(self).__name__} input", size=self.input_size)
        return _sample(image, self.grid.to(image.dtype), self.valid, wrap_columns=self.wrap_columns)

    def extra_repr(self) -> str:
        return f"input_size={self.input_size}, output_size={self.output_size}, wrap_columns={self.wrap_columns}"
