"""What the world looks like: styles, materials, procedural textures, lights and shading.

A *style* is a named look (floor/wall/door texture families and a colour palette per kind
of surface). A building draws its :class:`Material` s from its style with the building's
seed (:class:`MaterialTable`); :attr:`omnideep.sim.scene.MeshPart.material` indexes that
table. :func:`shade` turns the hits of a batch of rays into linear RGB radiance:

1. **albedo**: each material's texture family is a function of the 3D hit point and its
   normal (tiles with grout, wood planks, carpet, speckled linoleum, concrete, paint,
   brick, panels, wood grain, brushed metal, posters, ...);
2. **direct light**: the two nearest ceiling lights of the hit's region (looked up in a
   coarse raster), each with distance fall-off and a downward emission lobe;
3. **shadows**: floor hits read a floor shadow map baked once per building (two shadow
   rays per floor cell, blurred into soft penumbrae); other hits cast one shadow ray with
   :meth:`Scene.occluded` towards one of their two lights, drawn with probability
   proportional to its unshadowed contribution (an unbiased one-ray estimate of both
   lights' shadows: this is what ``rng`` is for);
4. **ambient**: a per-region term (rooms with their lights off are dim);
5. **floors**: Blinn-Phong highlights of the lights (their reflections on polished floors)
   plus a Fresnel sheen that mirrors the region's mean wall radiance at grazing angles.

Steps 2-4 (irradiance, shadows, ambient) vary over metres, so neighbouring hits on one
triangle share them: the omni camera's rays come in 8 x 8 pixel tiles, and lighting is
computed about once per 2 x 2 pixels (:func:`_light_pairs`); albedo and highlights stay per
hit.

The per-hit work is compiled (numba ``njit`` kernels, cached under ``__pycache__``): one
loop over the hits per step (pairs, irradiance, shadow rays, albedo, radiance), in float32
like the numpy passes they replaced.

Styles: :data:`TRAIN_STYLES` (``office``, ``lab``, ``school``) and :data:`HELD_OUT_STYLES`
(``hospital``, ``warehouse``, the shift split). The two groups share no texture family and no
palette colour (tests/sim/test_appearance.py checks both).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING

import numba
import numpy as np
from scipy import ndimage

from omnideep.classes import SEMANTIC
from omnideep.sim.scene import Hits

if TYPE_CHECKING:
    from omnideep.sim.building import Building

__all__ = [
    "Family",
    "Surface",
    "Material",
    "Style",
    "MaterialTable",
    "STYLES",
    "TRAIN_STYLES",
    "HELD_OUT_STYLES",
    "get_style",
    "albedo",
    "shade",
]


class Family(IntEnum):
    """Procedural texture families (functions of the hit point and normal)."""

    # used by the training styles
    PLAIN = 0
    PAINT = 1
    TILES = 2
    PLANKS = 3
    CARPET = 4
    CEILING_TILES = 5
    PANELS = 6
    WOOD_GRAIN = 7
    POSTER_BLOCKS = 8
    # used by the held-out styles
    LINOLEUM = 9
    CONCRETE = 10
    BRICK = 11
    BANDED = 12
    BRUSHED = 13
    MOTTLED = 14
    POSTER_STRIPES = 15


class Surface(IntEnum):
    """The kind of surface a material is drawn for (the building asks for one per role)."""

    FLOOR = 0
    WALL = 1
    CEILING = 2
    DOOR = 3
    FRAME = 4
    LIGHT = 5
    WOOD = 6
    METAL = 7
    FABRIC = 8
    PLASTIC = 9
    CARDBOARD = 10
    PLANT = 11
    POT = 12
    SKIN = 13
    CLOTHING = 14
    POSTER = 15
    BOARD = 16
    PILLAR = 17


@dataclass(frozen=True)
class Material:
    """One material of a building.

    Attributes:
        surface: what it was drawn for.
        family: its texture function.
        base: ``(3,)`` linear RGB albedo in [0, 1] (the main colour).
        accent: ``(3,)`` linear RGB second colour (grout, mortar, speckles, seams, stripes).
        scale: the texture's characteristic size in metres (tile, plank, brick, panel).
        gloss: specular strength in [0, 1] (floors: reflections of the lights).
        shininess: Blinn-Phong exponent of the highlight.
        emission: radiance multiplier of an emitting surface (lit ceiling panels), else 0.
        axis: 0 or 1, the texture's orientation on the surface (planks along u or v).
    """

    surface: Surface
    family: Family
    base: tuple[float, float, float]
    accent: tuple[float, float, float]
    scale: float
    gloss: float = 0.0
    shininess: float = 20.0
    emission: float = 0.0
    axis: int = 0


Colour = tuple[float, float, float]


@dataclass(frozen=True)
class Style:
    """A named look.

    Attributes:
        name: the style's name (one of :data:`STYLES`).
        held_out: True for the shift split's styles.
        families: texture families each surface may draw.
        palette: colours each surface may draw (display sRGB in [0, 1]; materials hold them
            linearised). ``accent`` colours are drawn from the same surface's list.
        floor_gloss: ``(lo, hi)`` specular strength of floors.
        light_intensity: ``(lo, hi)`` intensity of a ceiling light.
        ambient: ``(lo, hi)`` ambient radiance factor of lit regions.
    """

    name: str
    held_out: bool
    families: Mapping[Surface, tuple[Family, ...]]
    palette: Mapping[Surface, tuple[Colour, ...]]
    floor_gloss: tuple[float, float]
    light_intensity: tuple[float, float]
    ambient: tuple[float, float]


# --------------------------------------------------------------------------------------
# styles
# --------------------------------------------------------------------------------------

_S = Surface
_F = Family

_TRAIN_OBJECT_FAMILIES: dict[Surface, tuple[Family, ...]] = {
    _S.FRAME: (_F.PLAIN,),
    _S.LIGHT: (_F.PLAIN,),
    _S.WOOD: (_F.WOOD_GRAIN, _F.PLAIN),
    _S.METAL: (_F.PLAIN,),
    _S.FABRIC: (_F.PLAIN, _F.CARPET),
    _S.PLASTIC: (_F.PLAIN,),
    _S.CARDBOARD: (_F.PLAIN,),
    _S.PLANT: (_F.PLAIN,),
    _S.POT: (_F.PLAIN,),
    _S.SKIN: (_F.PLAIN,),
    _S.CLOTHING: (_F.PLAIN,),
    _S.POSTER: (_F.POSTER_BLOCKS,),
    _S.BOARD: (_F.PLAIN,),
    _S.PILLAR: (_F.PAINT,),
}

_HELD_OUT_OBJECT_FAMILIES: dict[Surface, tuple[Family, ...]] = {
    _S.FRAME: (_F.MOTTLED,),
    _S.LIGHT: (_F.MOTTLED,),
    _S.WOOD: (_F.MOTTLED,),
    _S.METAL: (_F.BRUSHED,),
    _S.FABRIC: (_F.MOTTLED,),
    _S.PLASTIC: (_F.MOTTLED,),
    _S.CARDBOARD: (_F.MOTTLED,),
    _S.PLANT: (_F.MOTTLED,),
    _S.POT: (_F.MOTTLED,),
    _S.SKIN: (_F.MOTTLED,),
    _S.CLOTHING: (_F.MOTTLED,),
    _S.POSTER: (_F.POSTER_STRIPES,),
    _S.BOARD: (_F.MOTTLED,),
    _S.PILLAR: (_F.CONCRETE,),
}

# Palettes (display sRGB). Every colour of a held-out style is at least 0.06 (RGB distance)
# from every colour of a training style, and the held-out palettes lean to hues the training
# ones avoid (mint, teal, ochre, rust); tests/sim/test_appearance.py checks the margin.
_TRAIN_PALETTES: dict[str, dict[Surface, tuple[Colour, ...]]] = {
    "office": {
        _S.FLOOR: ((0.42, 0.44, 0.50), (0.33, 0.36, 0.44), (0.55, 0.47, 0.38), (0.30, 0.30, 0.34)),
        _S.WALL: ((0.86, 0.84, 0.78), (0.80, 0.80, 0.82), (0.74, 0.70, 0.62)),
        _S.CEILING: ((0.90, 0.90, 0.88),),
        _S.DOOR: ((0.60, 0.42, 0.26), (0.70, 0.55, 0.36)),
        _S.FRAME: ((0.52, 0.53, 0.56), (0.40, 0.28, 0.18)),
        _S.LIGHT: ((1.0, 0.98, 0.94),),
        _S.WOOD: ((0.64, 0.48, 0.32), (0.78, 0.66, 0.48), (0.48, 0.34, 0.22)),
        _S.METAL: ((0.55, 0.56, 0.60), (0.25, 0.26, 0.29)),
        _S.FABRIC: ((0.18, 0.20, 0.30), (0.36, 0.12, 0.12), (0.22, 0.22, 0.24)),
        _S.PLASTIC: ((0.12, 0.12, 0.13), (0.80, 0.80, 0.78)),
        _S.CARDBOARD: ((0.62, 0.48, 0.32),),
        _S.PLANT: ((0.16, 0.36, 0.14), (0.24, 0.42, 0.18)),
        _S.POT: ((0.50, 0.30, 0.20), (0.85, 0.85, 0.83)),
        _S.SKIN: ((0.80, 0.62, 0.50), (0.52, 0.36, 0.26)),
        _S.CLOTHING: ((0.16, 0.18, 0.32), (0.42, 0.42, 0.46), (0.60, 0.14, 0.14)),
        _S.POSTER: ((0.90, 0.20, 0.16), (0.14, 0.34, 0.70), (0.96, 0.80, 0.18)),
        _S.BOARD: ((0.95, 0.95, 0.96),),
        _S.PILLAR: ((0.82, 0.82, 0.80),),
    },
    "lab": {
        _S.FLOOR: ((0.80, 0.80, 0.76), (0.66, 0.68, 0.70), (0.88, 0.86, 0.80)),
        _S.WALL: ((0.92, 0.92, 0.92), (0.84, 0.86, 0.90)),
        _S.CEILING: ((0.94, 0.94, 0.94),),
        _S.DOOR: ((0.36, 0.44, 0.60), (0.62, 0.64, 0.66)),
        _S.FRAME: ((0.72, 0.72, 0.74),),
        _S.LIGHT: ((0.94, 0.97, 1.0),),
        _S.WOOD: ((0.84, 0.78, 0.66), (0.56, 0.42, 0.28)),
        _S.METAL: ((0.66, 0.68, 0.72), (0.34, 0.36, 0.40)),
        _S.FABRIC: ((0.10, 0.10, 0.12), (0.20, 0.30, 0.50)),
        _S.PLASTIC: ((0.90, 0.90, 0.92), (0.16, 0.40, 0.72), (0.20, 0.20, 0.22)),
        _S.CARDBOARD: ((0.66, 0.52, 0.36),),
        _S.PLANT: ((0.20, 0.40, 0.16),),
        _S.POT: ((0.92, 0.92, 0.92),),
        _S.SKIN: ((0.76, 0.58, 0.46), (0.44, 0.30, 0.22)),
        _S.CLOTHING: ((0.94, 0.94, 0.94), (0.20, 0.24, 0.40)),
        _S.POSTER: ((0.14, 0.34, 0.70), (0.90, 0.90, 0.90), (0.90, 0.20, 0.16)),
        _S.BOARD: ((0.97, 0.97, 0.97), (0.20, 0.26, 0.24)),
        _S.PILLAR: ((0.88, 0.88, 0.90),),
    },
    "school": {
        _S.FLOOR: ((0.68, 0.50, 0.32), (0.58, 0.40, 0.24), (0.74, 0.60, 0.42)),
        _S.WALL: ((0.94, 0.88, 0.70), (0.78, 0.86, 0.94), (0.90, 0.80, 0.80)),
        _S.CEILING: ((0.92, 0.92, 0.90),),
        _S.DOOR: ((0.24, 0.48, 0.30), (0.72, 0.24, 0.18), (0.66, 0.50, 0.30)),
        _S.FRAME: ((0.30, 0.30, 0.32), (0.70, 0.54, 0.34)),
        _S.LIGHT: ((1.0, 0.96, 0.88),),
        _S.WOOD: ((0.72, 0.56, 0.36), (0.56, 0.40, 0.26)),
        _S.METAL: ((0.46, 0.48, 0.50),),
        _S.FABRIC: ((0.14, 0.30, 0.62), (0.80, 0.36, 0.10)),
        _S.PLASTIC: ((0.86, 0.30, 0.12), (0.10, 0.44, 0.66), (0.94, 0.76, 0.10)),
        _S.CARDBOARD: ((0.60, 0.46, 0.30),),
        _S.PLANT: ((0.22, 0.44, 0.20),),
        _S.POT: ((0.56, 0.30, 0.18),),
        _S.SKIN: ((0.82, 0.64, 0.52), (0.48, 0.32, 0.24)),
        _S.CLOTHING: ((0.70, 0.12, 0.16), (0.12, 0.22, 0.44), (0.30, 0.50, 0.20)),
        _S.POSTER: ((0.96, 0.80, 0.18), (0.30, 0.60, 0.20), (0.90, 0.20, 0.16)),
        _S.BOARD: ((0.14, 0.24, 0.20), (0.96, 0.96, 0.96)),
        _S.PILLAR: ((0.86, 0.84, 0.78),),
    },
}

_HELD_OUT_PALETTES: dict[str, dict[Surface, tuple[Colour, ...]]] = {
    "hospital": {
        _S.FLOOR: ((0.52, 0.74, 0.68), (0.38, 0.62, 0.64), (0.70, 0.80, 0.62)),
        _S.WALL: ((0.78, 0.94, 0.86), (0.64, 0.84, 0.86), (0.96, 0.94, 0.74)),
        _S.CEILING: ((0.88, 0.98, 0.95),),
        _S.DOOR: ((0.60, 0.74, 0.82), (0.52, 0.70, 0.58)),
        _S.FRAME: ((0.36, 0.58, 0.56),),
        _S.LIGHT: ((0.86, 1.0, 0.96),),
        _S.WOOD: ((0.86, 0.74, 0.56),),
        _S.METAL: ((0.74, 0.80, 0.80), (0.56, 0.66, 0.58)),
        _S.FABRIC: ((0.10, 0.46, 0.48), (0.46, 0.62, 0.30)),
        _S.PLASTIC: ((0.86, 0.97, 0.90), (0.30, 0.70, 0.76)),
        _S.CARDBOARD: ((0.80, 0.70, 0.40),),
        _S.PLANT: ((0.08, 0.50, 0.30),),
        _S.POT: ((0.26, 0.56, 0.54),),
        _S.SKIN: ((0.92, 0.72, 0.60), (0.36, 0.22, 0.14)),
        _S.CLOTHING: ((0.40, 0.76, 0.72), (0.62, 0.80, 0.94)),
        _S.POSTER: ((0.10, 0.62, 0.56), (0.86, 0.92, 1.0), (0.56, 0.22, 0.50)),
        _S.BOARD: ((0.80, 0.96, 0.94),),
        _S.PILLAR: ((0.70, 0.90, 0.80),),
    },
    "warehouse": {
        _S.FLOOR: ((0.58, 0.56, 0.42), (0.46, 0.44, 0.36), (0.64, 0.60, 0.50)),
        _S.WALL: ((0.62, 0.30, 0.20), (0.58, 0.22, 0.16), (0.70, 0.66, 0.50)),
        _S.CEILING: ((0.40, 0.38, 0.30),),
        _S.DOOR: ((0.86, 0.62, 0.06), (0.30, 0.40, 0.22)),
        _S.FRAME: ((0.16, 0.12, 0.06),),
        _S.LIGHT: ((1.0, 0.88, 0.66),),
        _S.WOOD: ((0.70, 0.56, 0.20), (0.42, 0.30, 0.10)),
        _S.METAL: ((0.28, 0.34, 0.20), (0.86, 0.40, 0.04)),
        _S.FABRIC: ((0.50, 0.36, 0.10),),
        _S.PLASTIC: ((0.98, 0.50, 0.02), (0.04, 0.30, 0.16)),
        _S.CARDBOARD: ((0.80, 0.58, 0.20), (0.50, 0.38, 0.16)),
        _S.PLANT: ((0.32, 0.46, 0.04),),
        _S.POT: ((0.36, 0.20, 0.04),),
        _S.SKIN: ((0.96, 0.78, 0.58), (0.30, 0.18, 0.10)),
        _S.CLOTHING: ((1.0, 0.60, 0.0), (0.28, 0.40, 0.08)),
        _S.POSTER: ((1.0, 0.86, 0.0), (0.04, 0.04, 0.02), (0.98, 0.30, 0.0)),
        _S.BOARD: ((0.66, 0.58, 0.22),),
        _S.PILLAR: ((0.60, 0.56, 0.44),),
    },
}

_TRAIN_FAMILIES: dict[str, dict[Surface, tuple[Family, ...]]] = {
    "office": {
        _S.FLOOR: (_F.CARPET, _F.PLANKS),
        _S.WALL: (_F.PAINT, _F.PANELS),
        _S.CEILING: (_F.CEILING_TILES,),
        _S.DOOR: (_F.WOOD_GRAIN,),
    },
    "lab": {
        _S.FLOOR: (_F.TILES,),
        _S.WALL: (_F.PAINT,),
        _S.CEILING: (_F.CEILING_TILES,),
        _S.DOOR: (_F.PAINT, _F.WOOD_GRAIN),
    },
    "school": {
        _S.FLOOR: (_F.PLANKS, _F.TILES),
        _S.WALL: (_F.PAINT, _F.PANELS),
        _S.CEILING: (_F.CEILING_TILES, _F.PAINT),
        _S.DOOR: (_F.PAINT, _F.WOOD_GRAIN),
    },
}

_HELD_OUT_FAMILIES: dict[str, dict[Surface, tuple[Family, ...]]] = {
    "hospital": {
        _S.FLOOR: (_F.LINOLEUM,),
        _S.WALL: (_F.BANDED,),
        _S.CEILING: (_F.MOTTLED,),
        _S.DOOR: (_F.BRUSHED, _F.MOTTLED),
    },
    "warehouse": {
        _S.FLOOR: (_F.CONCRETE,),
        _S.WALL: (_F.BRICK, _F.CONCRETE),
        _S.CEILING: (_F.CONCRETE,),
        _S.DOOR: (_F.BRUSHED,),
    },
}

_STYLE_LIGHTING: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    # floor gloss, light intensity, ambient
    "office": ((0.0, 0.25), (1.4, 2.0), (0.10, 0.16)),
    "lab": ((0.2, 0.6), (1.6, 2.2), (0.12, 0.18)),
    "school": ((0.15, 0.45), (1.3, 1.9), (0.10, 0.16)),
    "hospital": ((0.35, 0.8), (1.7, 2.3), (0.12, 0.18)),
    "warehouse": ((0.05, 0.3), (1.0, 1.6), (0.05, 0.10)),
}


def _make_styles() -> dict[str, Style]:
    styles = {}
    for held_out, palettes, families, objects in (
        (False, _TRAIN_PALETTES, _TRAIN_FAMILIES, _TRAIN_OBJECT_FAMILIES),
        (True, _HELD_OUT_PALETTES, _HELD_OUT_FAMILIES, _HELD_OUT_OBJECT_FAMILIES),
    ):
        for name, palette in palettes.items():
            gloss, light, ambient = _STYLE_LIGHTING[name]
            styles[name] = Style(
                name=name,
                held_out=held_out,
                families={**objects, **families[name]},
                palette=palette,
                floor_gloss=gloss,
                light_intensity=light,
                ambient=ambient,
            )
    return styles


_STYLES = _make_styles()

#: Every named style.
STYLES: tuple[str, ...] = tuple(_STYLES)
#: Styles of the training, validation and test splits.
TRAIN_STYLES: tuple[str, ...] = tuple(n for n, s in _STYLES.items() if not s.held_out)
#: Styles held out for the shift split: no texture family or palette colour in common with
#: :data:`TRAIN_STYLES`.
HELD_OUT_STYLES: tuple[str, ...] = tuple(n for n, s in _STYLES.items() if s.held_out)


def get_style(name: str) -> Style:
    """The :class:`Style` called ``name``; an unknown name raises listing the known ones."""
    if name not in _STYLES:
        raise ValueError(f"unknown appearance style {name!r} (known: {list(STYLES)})")
    return _STYLES[name]


# --------------------------------------------------------------------------------------
# materials
# --------------------------------------------------------------------------------------

_SCALE = {  # (lo, hi) characteristic size of a family's pattern, metres
    _F.TILES: (0.30, 0.60),
    _F.PLANKS: (0.12, 0.22),
    _F.CARPET: (0.5, 0.5),
    _F.CEILING_TILES: (0.6, 0.6),
    _F.PANELS: (0.6, 1.2),
    _F.WOOD_GRAIN: (0.02, 0.05),
    _F.POSTER_BLOCKS: (0.08, 0.16),
    _F.CONCRETE: (3.0, 5.0),
    _F.BRICK: (0.215, 0.30),
    _F.BANDED: (0.9, 1.1),
    _F.POSTER_STRIPES: (0.04, 0.10),
}


def _linear(c: Colour) -> np.ndarray:
    return np.asarray(c, np.float64) ** 2.2


class MaterialTable:
    """The materials of one building, drawn from its style.

    Args:
        style: the style's name (one of :data:`STYLES`).
    """

    def __init__(self, style: str) -> None:
        self.style = get_style(style)
        self.materials: list[Material] = []

    def add(self, surface: Surface, rng: np.random.Generator, *, emission: float = 0.0) -> int:
        """Draw a material for ``surface`` from the style; returns its index."""
        st = self.style
        families = st.families[surface]
        colours = st.palette[surface]
        family = families[int(rng.integers(len(families)))]
        base = _linear(colours[int(rng.integers(len(colours)))]) * rng.uniform(0.92, 1.08, 3)
        if len(colours) > 1 and family in (
            _F.POSTER_BLOCKS,
            _F.POSTER_STRIPES,
            _F.PANELS,
            _F.BANDED,
        ):
            accent = _linear(colours[int(rng.integers(len(colours)))])
        elif family in (_F.TILES, _F.CEILING_TILES, _F.BRICK):
            accent = base * rng.uniform(0.45, 0.75)  # grout / T-bars / mortar
        elif family is _F.LINOLEUM:
            accent = np.clip(base * 0.35 + rng.uniform(0.0, 0.4, 3) ** 2, 0, 1)
        else:
            accent = base * rng.uniform(0.55, 0.8)
        lo, hi = _SCALE.get(family, (1.0, 1.0))
        gloss, shininess = 0.0, 20.0
        if surface is _S.FLOOR:
            gloss = float(rng.uniform(*st.floor_gloss)) * (0.3 if family is _F.CARPET else 1.0)
            shininess = float(rng.uniform(30.0, 120.0))
        elif surface in (_S.METAL, _S.PLASTIC, _S.BOARD, _S.DOOR):
            gloss, shininess = float(rng.uniform(0.05, 0.25)), float(rng.uniform(15.0, 60.0))
        mat = Material(
            surface=surface,
            family=family,
            base=tuple(float(x) for x in np.clip(base, 0.0, 1.0)),
            accent=tuple(float(x) for x in np.clip(accent, 0.0, 1.0)),
            scale=float(rng.uniform(lo, hi)),
            gloss=gloss,
            shininess=shininess,
            emission=float(emission),
            axis=int(rng.integers(2)),
        )
        self.materials.append(mat)
        return len(self.materials) - 1


# --------------------------------------------------------------------------------------
# procedural textures: (u, v) surface coordinates, hashes, value noise
# --------------------------------------------------------------------------------------


_LUT_BITS = 10  # noise tables are 1024 x 1024 texels (periodic)
_LUT_MASK = (1 << _LUT_BITS) - 1
_SMOOTH_TEXELS = 16  # texels per feature of the smooth noise table


def _noise_tables() -> tuple[np.ndarray, np.ndarray]:
    """Flattened white-noise and smooth-noise lookup tables (fixed seed: part of the look)."""
    g = np.random.default_rng(0x0D1CE)
    size = 1 << _LUT_BITS
    white = g.random((size, size), dtype=np.float32)
    n = size // _SMOOTH_TEXELS
    lattice = g.random((n + 1, n + 1), dtype=np.float32)
    lattice[-1, :], lattice[:, -1] = lattice[0, :], lattice[:, 0]  # periodic
    f = (np.arange(size) % _SMOOTH_TEXELS + 0.5) / _SMOOTH_TEXELS
    f = (f * f * (3 - 2 * f)).astype(np.float32)
    k = np.arange(size) // _SMOOTH_TEXELS
    a, b = lattice[k][:, k], lattice[k][:, k + 1]
    c, d = lattice[k + 1][:, k], lattice[k + 1][:, k + 1]
    top = a + (b - a) * f[None, :]
    smooth = top + (c + (d - c) * f[None, :] - top) * f[:, None]
    return white.ravel(), smooth.astype(np.float32).ravel()


_WHITE, _SMOOTH = _noise_tables()


# The texture functions below are compiled kernels (numba) evaluated per hit, in float32
# like the numpy passes they replace: every constant is a float32 (``_f``), so that no
# operation widens to float64 unless written so.
_f = np.float32


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _hash_cell(i, j, salt):
    """The entry of the white-noise table :data:`_WHITE` (period 1024 cells) that gives
    integer-valued float32 cell ``(i, j)`` its pseudo-random number in [0, 1)."""
    ii = (np.int32(i) + salt * 131) & _LUT_MASK
    jj = (np.int32(j) + salt * 71) & _LUT_MASK
    return (jj << _LUT_BITS) | ii


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _noise_cell(u, v, salt):
    """The entry of the smooth-noise table :data:`_SMOOTH` (a smoothstep-interpolated
    lattice of unit feature size, sampled at 1/16 of a feature) at float32 ``(u, v)``."""
    ii = (np.int32(u * _f(_SMOOTH_TEXELS)) + salt * 131) & _LUT_MASK
    jj = (np.int32(v * _f(_SMOOTH_TEXELS)) + salt * 71) & _LUT_MASK
    return (jj << _LUT_BITS) | ii


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _mix(a, b, w):
    """``a + (b - a) w`` per channel of RGB triples ``a, b``."""
    return (a[0] + (b[0] - a[0]) * w, a[1] + (b[1] - a[1]) * w, a[2] + (b[2] - a[2]) * w)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _times(a, w):
    """RGB triple ``a`` times ``w``."""
    return (a[0] * w, a[1] * w, a[2] * w)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _albedo_rows(white, smooth, family, base, accent, scale, axis, rows, material, p, n, out):
    """Procedural albedo in [0, 1] of the hits at ``rows`` ``(m,)`` of ``material`` ``(N,)``,
    planar points ``p`` and normals ``n`` ``(3, N)``, into the same columns of ``out``
    ``(3, N)`` (float32 throughout, as the numpy passes this replaced).

    ``white, smooth``: the noise tables :data:`_WHITE` and :data:`_SMOOTH`; ``family ..
    axis``: the :class:`_MaterialArrays` columns. Surface coordinates: floors, ceilings and
    tops use ``u, v = x, y``; walls the horizontal axis they run along and ``z``. (The
    textures are written out here, in the loop, rather than in functions taking the tables:
    numba counts references to arrays passed to a function, per call.)"""
    zero, one = _f(0.0), _f(1.0)
    for q in range(rows.shape[0]):
        i = rows[q]
        m = material[i]
        p0, p1, z = p[0, i], p[1, i], p[2, i]
        horizontal = abs(n[2, i]) > _f(0.5)
        u = p0 if horizontal or abs(n[0, i]) <= abs(n[1, i]) else p1
        v = p1 if horizontal else z
        fam = family[m]
        bas = (base[0, m], base[1, m], base[2, m])
        acc = (accent[0, m], accent[1, m], accent[2, m])
        s = scale[m]
        rgb = bas  # PLAIN
        if fam == 1:  # PAINT
            rgb = _times(bas, _f(0.95) + _f(0.08) * smooth[_noise_cell(u * _f(1.7), v * _f(1.7), 3)])
        elif fam == 2:  # TILES: grout lines, a tone per tile, some floors alternate colours
            iu, iv = np.floor(u / s), np.floor(v / s)
            if (u - iu * s) < _f(0.006) or (v - iv * s) < _f(0.006):
                rgb = acc
            else:
                tone = _f(0.9) + _f(0.18) * white[_hash_cell(iu, iv, 7)]
                if (iu + iv) % 2 == 0 and m % 3 == 0:
                    rgb = _times(_times(bas, _f(0.8)), tone)
                else:
                    rgb = _times(bas, tone)
        elif fam == 3:  # PLANKS (along y instead of x on horizontal surfaces of axis 1)
            pu, pv = (v, u) if horizontal and axis[m] == 1 else (u, v)
            row = np.floor(pv / s)
            length = s * _f(9.0)
            shift = white[_hash_cell(row, row, 11)] * length
            col = np.floor((pu + shift) / length)
            if (pv - row * s) < _f(0.004) or ((pu + shift) - col * length) < _f(0.006):
                rgb = _times(acc, _f(0.5))  # seams
            else:
                tone = white[_hash_cell(row, col, 5)]
                grain = _f(0.5) + _f(0.5) * np.sin(pu * _f(23.0) + _f(6.0) * np.sin(pv * _f(31.0) + row))
                rgb = _mix(bas, acc, _f(0.55) * tone + _f(0.25) * grain)
        elif fam == 4:  # CARPET
            fine = white[_hash_cell(np.floor(u * _f(250.0)), np.floor(v * _f(250.0)), 2)]
            tile = white[_hash_cell(np.floor(u / s), np.floor(v / s), 9)]
            rgb = _times(_mix(bas, acc, _f(0.45) * fine + _f(0.25) * tile), _f(0.9) + _f(0.1) * fine)
        elif fam == 5:  # CEILING_TILES: T-bars and dots
            if (u - np.floor(u / s) * s) < _f(0.025) or (v - np.floor(v / s) * s) < _f(0.025):
                rgb = acc
            elif white[_hash_cell(np.floor(u * _f(120.0)), np.floor(v * _f(120.0)), 4)] > _f(0.85):
                rgb = (_f(bas[0] * 0.85), _f(bas[1] * 0.85), _f(bas[2] * 0.85))  # (in float64)
        elif fam == 6:  # PANELS: seams, wainscot and rail
            rgb = acc if z < _f(0.9) else bas
            if z > _f(0.9) and z < _f(0.95):
                rgb = _times(acc, _f(0.6))
            if (u - np.floor(u / s) * s) < _f(0.01) and not horizontal:
                rgb = _times(rgb, _f(0.6))
        elif fam == 7:  # WOOD_GRAIN
            along, across = (u, v) if horizontal else (v, u)
            grain = _f(0.5) + _f(0.5) * np.sin(across / s + _f(2.5) * np.sin(along * _f(2.1) + across * _f(3.0)))
            rgb = _mix(bas, acc, _f(0.6) * grain)
        elif fam == 8:  # POSTER_BLOCKS
            h = white[_hash_cell(np.floor(u / s), np.floor(v / (s * _f(1.3))), 13)]
            if h >= _f(0.7):
                rgb = (_f(0.85), _f(0.85), _f(0.85))
            elif h >= _f(0.4):
                rgb = acc
        elif fam == 9:  # LINOLEUM: speckles
            speck = white[_hash_cell(np.floor(u * _f(300.0)), np.floor(v * _f(300.0)), 17)]
            if speck > _f(0.96):
                rgb = (_f(0.9) - _f(0.3) * acc[0], _f(0.9) - _f(0.3) * acc[1], _f(0.9) - _f(0.3) * acc[2])
            elif speck > _f(0.86):
                rgb = acc
            else:
                rgb = _times(bas, _f(0.94) + _f(0.1) * smooth[_noise_cell(u * _f(0.8), v * _f(0.8), 19)])
        elif fam == 10:  # CONCRETE: two octaves of noise, specks, joints on floors
            if horizontal and (
                (u - np.floor(u / s) * s) < _f(0.01) or (v - np.floor(v / s) * s) < _f(0.01)
            ):
                rgb = _times(acc, _f(0.5))
            else:
                noise = _f(0.6) * smooth[_noise_cell(u * _f(1.3), v * _f(1.3), 23)]
                noise += _f(0.4) * smooth[_noise_cell(u * _f(7.0), v * _f(7.0), 29)]
                speck = white[_hash_cell(np.floor(u * _f(200.0)), np.floor(v * _f(200.0)), 31)]
                rgb = _times(_mix(acc, bas, _f(0.35) + _f(0.65) * noise), _f(0.93) + _f(0.1) * speck)
        elif fam == 11:  # BRICK: rows offset by half a brick, mortar
            bh = s * _f(0.3)
            row = np.floor(v / bh)
            uu = u + (row % _f(2.0)) * s * _f(0.5)
            col = np.floor(uu / s)
            if (v - row * bh) < _f(0.01) or (uu - col * s) < _f(0.01):
                rgb = acc
            else:
                rgb = _times(bas, _f(0.8) + _f(0.35) * white[_hash_cell(row, col, 37)])
        elif fam == 12:  # BANDED: a band at the scale's height and a skirting
            if z < _f(0.12) and not horizontal:
                rgb = _times(acc, _f(0.5))
            elif z > s and z < s + _f(0.18) and not horizontal:
                rgb = acc
        elif fam == 13:  # BRUSHED: streaks and a kick plate
            if z < _f(0.25) and not horizontal:
                rgb = acc
            else:
                streak = white[_hash_cell(np.floor(v * _f(400.0)), np.floor(u * _f(3.0)), 41)]
                rgb = _times(bas, _f(0.88) + _f(0.14) * streak)
        elif fam == 14:  # MOTTLED
            noise = smooth[_noise_cell(u * _f(4.0), v * _f(4.0) + z * _f(4.0), 43)]
            rgb = _mix(bas, acc, _f(0.5) * noise)
        elif fam == 15:  # POSTER_STRIPES
            stripe = np.floor((u + v) / s) % _f(3.0)
            if stripe == 1:
                rgb = acc
            elif stripe != 0:
                rgb = (_f(0.08), _f(0.08), _f(0.08))
        out[0, i] = min(max(rgb[0], zero), one)
        out[1, i] = min(max(rgb[1], zero), one)
        out[2, i] = min(max(rgb[2], zero), one)


@dataclass
class _MaterialArrays:
    """A material table as arrays, for per-hit gathers."""

    family: np.ndarray  # (M,) int8
    base: np.ndarray  # (3, M) float32, planar
    accent: np.ndarray  # (3, M)
    scale: np.ndarray  # (M,)
    axis: np.ndarray  # (M,) int
    gloss: np.ndarray  # (M,)
    shininess: np.ndarray  # (M,)
    emission: np.ndarray  # (M,)

    @classmethod
    def of(cls, materials: list[Material]) -> _MaterialArrays:
        return cls(
            family=np.array([m.family for m in materials], np.int8).reshape(-1),
            base=np.ascontiguousarray(
                np.array([m.base for m in materials], np.float32).reshape(-1, 3).T
            ),
            accent=np.ascontiguousarray(
                np.array([m.accent for m in materials], np.float32).reshape(-1, 3).T
            ),
            scale=np.array([m.scale for m in materials], np.float32),
            axis=np.array([m.axis for m in materials], np.int64),
            gloss=np.array([m.gloss for m in materials], np.float32),
            shininess=np.array([m.shininess for m in materials], np.float32),
            emission=np.array([m.emission for m in materials], np.float32),
        )


def albedo(
    materials: list[Material], material: np.ndarray, point: np.ndarray, normal: np.ndarray
) -> np.ndarray:
    """Procedural albedo of hit points.

    Args:
        materials: the material table.
        material: ``(n,)`` int indices into ``materials`` (all valid).
        point: ``(n, 3)`` world hit points, metres.
        normal: ``(n, 3)`` unit normals.

    Returns:
        ``(n, 3)`` float32 linear RGB albedo in [0, 1].
    """
    material = np.asarray(material, np.int64).reshape(-1)
    point, normal = np.asarray(point, np.float32), np.asarray(normal, np.float32)
    n = len(material)
    if point.shape != (n, 3) or normal.shape != (n, 3):
        raise ValueError(
            f"albedo: need point and normal of shape ({n}, 3), got {point.shape} and {normal.shape}"
        )
    if n and (material.min() < 0 or material.max() >= len(materials)):
        raise ValueError(
            f"albedo: material indices must be in [0, {len(materials)}), got {material.min()}..{material.max()}"
        )
    tab = _MaterialArrays.of(materials)
    out = np.empty((3, n), np.float32)
    _albedo_rows(
        _WHITE, _SMOOTH, tab.family, tab.base, tab.accent, tab.scale, tab.axis, np.arange(n),
        material, np.ascontiguousarray(point.T), np.ascontiguousarray(normal.T), out,
    )
    return np.ascontiguousarray(out.T)


# --------------------------------------------------------------------------------------
# lighting
# --------------------------------------------------------------------------------------

_LIGHT_CELL = 0.25  # metres per cell of the nearest-lights search (then upsampled)
_FALLOFF = 2.5  # metres: a light's irradiance halves at this distance
_FLOOR_OFFSET = 0.02  # metres above the floor where the floor shadow map is baked
_NUDGE = 0.06  # metres along the normal to the map cell a surface faces
_OTHER_REGION_PENALTY = 4.0  # metres added to the distance of a light of another region
_PENUMBRA_CELLS = 2.0  # sigma of the floor shadow map's blur, cells (0.1 m at 0.05 m/cell)
_VOLUME_DZ = 0.15  # metres per level of the baked visibility volume along the walls
_VOLUME_BAND = 2  # cells: the volume covers free cells this close to an obstacle
_BOUNCE = 0.22  # share of a light's fall-off the floor bounces onto a surface facing down
_UNLIT_AMBIENT = 0.35  # ambient of a region without lit lights, relative to a lit one
_SPEC_CUTOFF = 0.6  # n.h below which a highlight is negligible (not evaluated)
_PANEL_HALF = 0.25  # metres: half size of the light panel area a shadow ray aims at
_MIN_GLOSS = 0.02  # floors below this gloss get no highlight or sheen
_SHEEN = 6.0  # mirrored wall radiance at grazing angles, in units of the ambient
_PAIR_REACH = 0.05  # neighbouring hits this far apart per metre of ray share their lighting


@dataclass
class _ShadingCache:
    """Per-building shading data on the building's map grid, flattened (cell = j * cols + i),
    computed once, on the first :func:`shade`.

    Visibility of each cell's two nearest lights is baked into ``visibility``: first a volume
    over the points within :data:`_VOLUME_BAND` cells of walls and furniture sides, in levels
    of :data:`_VOLUME_DZ` (the ``row`` of a cell's record, -1: not baked, so a hit there casts
    a shadow ray), then the floor (soft, blurred), one value per cell.
    """

    table: _MaterialArrays
    lights: np.ndarray  # (L, 4) float32 rows: position (metres) and intensity
    lights_planar: np.ndarray  # (4, L) float32: the same, planar (contiguous per-hit gathers)
    # (cells,) :data:`_CELL` records: the two nearest lights, the cell's row in the volume
    # (-1: not baked, so a hit there casts a shadow ray), its ambient and the share of the
    # lights' fall-off the floor bounces back (0 if unlit); one gather per hit reads them all
    cells: np.ndarray
    wall: np.ndarray  # (3,) float32 mean wall albedo (what a glossy floor mirrors)
    # (baked cells * levels + cells, 4) float32: the volume, then the floor; row e holds the
    # visibility of both lights at e and at the level above (the floor: e again), so one
    # gather gives what the interpolation in height needs
    visibility: np.ndarray
    floor_offset: int  # where the floor map starts in ``visibility``
    levels: int
    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]
    single_light: bool  # one light in the building: both "nearest lights" are the same one
    # float64 (origin x, origin y, 1 / resolution, cols, rows, levels, floor_offset): what
    # the lighting kernel reads of the above
    geometry: np.ndarray


#: A map cell's shading record (:attr:`_ShadingCache.cells`).
_CELL = np.dtype(
    [
        ("near0", np.int16),
        ("near1", np.int16),
        ("row", np.int32),
        ("ambient", np.float32),
        ("bounce", np.float32),
    ]
)


def _pack_visibility(volume: np.ndarray, floor: np.ndarray, levels: int) -> np.ndarray:
    """The ``visibility`` table of :class:`_ShadingCache` from the volume ``(2, n * levels)``
    and the floor ``(2, cells)``."""
    above = np.concatenate([volume[:, 1:], volume[:, -1:]], axis=1)  # the level above
    top = np.arange(levels - 1, volume.shape[1], levels)
    above[:, top] = volume[:, top]  # the top level has none (never read: levels are clipped)
    rows = np.concatenate([np.concatenate([volume, above]), np.concatenate([floor, floor])], 1)
    return np.ascontiguousarray(rows.T.astype(np.float32))


def _nearest_lights(
    region_map: np.ndarray,
    res: float,
    origin: tuple[float, float],
    light_pos: np.ndarray,
    light_region: np.ndarray,
) -> np.ndarray:
    """``(2, rows, cols)`` indices of each cell's two nearest lights, preferring lights of the
    cell's own region (searched on a coarse grid, then upsampled)."""
    rows, cols = region_map.shape
    step = max(1, int(round(_LIGHT_CELL / res)))
    cj = np.minimum(np.arange(0, rows, step) + step // 2, rows - 1)
    ci = np.minimum(np.arange(0, cols, step) + step // 2, cols - 1)
    creg = region_map[cj][:, ci]
    gx = origin[0] + (ci + 0.5) * res
    gy = origin[1] + (cj + 0.5) * res
    d = np.hypot(gx[None, :, None] - light_pos[:, 0], gy[:, None, None] - light_pos[:, 1])
    d += _OTHER_REGION_PENALTY * (creg[..., None] != light_region)
    k = min(2, len(light_pos))
    near = np.argsort(d, axis=-1, kind="stable")[..., :k]
    if k == 1:
        near = np.concatenate([near, near], axis=-1)
    near = np.repeat(np.repeat(near, step, axis=0), step, axis=1)[:rows, :cols]
    return np.moveaxis(near, -1, 0).astype(np.int32)


def _visibility(
    building: Building, points: np.ndarray, light_pos: np.ndarray, near: np.ndarray
) -> np.ndarray:
    """``(2, n)`` float32: whether each point sees its two lights (``near``: (2, n))."""
    scene = building.current_scene()
    vis = np.empty((2, len(points)), np.float32)
    for k in range(2):
        d = light_pos[near[k]] - points
        dist = np.linalg.norm(d, axis=1)
        vis[k] = ~scene.occluded(points, d / np.maximum(dist, 1e-6)[:, None], dist)
    return vis


def _bake_floor(building: Building, light_pos: np.ndarray, near: np.ndarray) -> np.ndarray:
    """``(2, rows, cols)`` visibility of each floor cell's two nearest lights, blurred into
    soft penumbrae."""
    rmap, res, origin = building.region_map, building.map_resolution, building.map_origin
    vis = np.ones((2,) + rmap.shape, np.float32)
    jj, ii = np.nonzero(rmap >= 0)
    p = np.stack(
        [
            origin[0] + (ii + 0.5) * res,
            origin[1] + (jj + 0.5) * res,
            np.full(len(jj), _FLOOR_OFFSET),
        ],
        1,
    )
    vis[:, jj, ii] = _visibility(building, p.astype(np.float32), light_pos, near[:, jj, ii])
    inside = (rmap >= 0).astype(np.float32)
    wsum = np.maximum(ndimage.gaussian_filter(inside, _PENUMBRA_CELLS), 1e-3)
    for k in range(2):
        vis[k] = ndimage.gaussian_filter(vis[k] * inside, _PENUMBRA_CELLS) / wsum
    return np.clip(vis, 0.0, 1.0)


def _bake_volume(building: Building, light_pos: np.ndarray, near: np.ndarray, levels: int):
    """Visibility of the two nearest lights at ``levels`` heights over every free cell next
    to an obstacle or a door opening (where hits on walls, lintels and furniture sides look
    up): (index (cells,), (2, n * levels))."""
    free = building.free_map
    res, origin = building.map_resolution, building.map_origin
    solid = ~free  # obstacles at floor level, plus the lintels over door openings
    t = building.plan.wall_thickness
    for d in building.plan.doors:
        hx, hy = (d.gap / 2, t / 2) if d.axis == 0 else (t / 2, d.gap / 2)
        i0, i1 = int((d.x - hx - origin[0]) / res), int(math.ceil((d.x + hx - origin[0]) / res))
        j0, j1 = int((d.y - hy - origin[1]) / res), int(math.ceil((d.y + hy - origin[1]) / res))
        solid[max(j0, 0) : j1, max(i0, 0) : i1] = True
    band = free & ndimage.binary_dilation(solid, iterations=_VOLUME_BAND)
    jj, ii = np.nonzero(band)
    index = np.full(free.size, -1, np.int32)
    index[jj * free.shape[1] + ii] = np.arange(len(jj), dtype=np.int32)
    z = (np.arange(levels) + 0.5) * _VOLUME_DZ
    p = np.empty((len(jj), levels, 3), np.float32)
    p[..., 0] = (origin[0] + (ii + 0.5) * res)[:, None]
    p[..., 1] = (origin[1] + (jj + 0.5) * res)[:, None]
    p[..., 2] = z[None, :]
    kk = np.repeat(near[:, jj, ii], levels, axis=1)
    vis = _visibility(building, p.reshape(-1, 3), light_pos, kk).reshape(2, len(jj), levels)
    # soft shadow edges: blur along the height, then twice over the 4-neighbours in the band
    vis = ndimage.gaussian_filter1d(vis, 1.0, axis=2)
    cols = free.shape[1]
    cells = jj * cols + ii
    nbrs = []
    for off in (-1, 1, -cols, cols):
        nb = cells + off
        ok = (nb >= 0) & (nb < free.size)
        nbrs.append(np.where(ok, index[np.clip(nb, 0, free.size - 1)], -1))
    for _ in range(2):
        acc, wsum = vis.copy(), np.ones((1, len(jj), 1), np.float32)
        for nb in nbrs:
            ok = (nb >= 0)[None, :, None]
            acc += np.where(ok, vis[:, np.maximum(nb, 0)], 0.0)
            wsum = wsum + ok
        vis = acc / wsum
    return index, np.ascontiguousarray(vis.reshape(2, -1).astype(np.float32))


def _shading_cache(building: Building) -> _ShadingCache:
    cache = building._cache.get("shading")
    if cache is not None:
        return cache
    st = get_style(building.style)
    rmap, res, origin = building.region_map, building.map_resolution, building.map_origin
    rows, cols = rmap.shape
    lights = np.asarray(building.lights, np.float32).reshape(-1, 4)
    if len(lights) == 0:
        lights = np.array(
            [[origin[0], origin[1], building.ceiling_height, 0.0]], np.float32
        )  # one dark light
    light_pos = np.ascontiguousarray(lights[:, :3])
    li = np.clip(((light_pos[:, 0] - origin[0]) / res).astype(np.int64), 0, cols - 1)
    lj = np.clip(((light_pos[:, 1] - origin[1]) / res).astype(np.int64), 0, rows - 1)
    light_region = rmap[lj, li]
    near = _nearest_lights(rmap, res, origin, light_pos, light_region)
    # ambient per region: the style's level, lower where no light of the region is lit
    nreg = len(building.plan.regions)
    base = float(np.random.default_rng([building.seed & 0xFFFFFFFF, 99]).uniform(*st.ambient))
    lit = np.zeros(nreg, bool)
    lit[light_region[(light_region >= 0) & (lights[:, 3] > 0)]] = True
    region_ambient = np.append(
        np.where(lit, base, base * _UNLIT_AMBIENT), base * _UNLIT_AMBIENT
    ).astype(np.float32)
    walls = [m.base for m in building.materials if m.surface is _S.WALL] or [(0.5, 0.5, 0.5)]
    wall = np.asarray(walls, np.float32).mean(axis=0)
    cell_region = rmap.ravel().astype(np.int64)  # -1 picks the trailing "outside" entry
    levels = max(1, int(math.ceil(building.ceiling_height / _VOLUME_DZ)))
    volume_index, volume = _bake_volume(building, light_pos, near, levels)
    if len(lights) > np.iinfo(np.int16).max:
        raise ValueError(f"shade supports at most 32767 lights per building, got {len(lights)}")
    cells = np.empty(rows * cols, _CELL)
    cells["near0"], cells["near1"] = near.reshape(2, -1)
    cells["row"] = volume_index
    cells["ambient"] = region_ambient[cell_region]
    cells["bounce"] = np.append(np.where(lit, _BOUNCE, 0.0), 0.0).astype(np.float32)[cell_region]
    cache = _ShadingCache(
        table=_MaterialArrays.of(building.materials),
        lights=np.ascontiguousarray(lights, np.float32),
        lights_planar=np.ascontiguousarray(lights.T, np.float32),
        cells=cells,
        wall=wall,
        visibility=_pack_visibility(
            volume, _bake_floor(building, light_pos, near).reshape(2, -1), levels
        ),
        floor_offset=volume.shape[1],
        levels=levels,
        origin=origin,
        resolution=res,
        shape=(rows, cols),
        single_light=len(light_pos) == 1,
        geometry=np.array(
            [origin[0], origin[1], 1.0 / res, cols, rows, levels, volume.shape[1]], np.float64
        ),
    )
    building._cache["shading"] = cache
    return cache


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _pair_sources(triangle, p, t, rows, lead, share):
    """:func:`_light_pairs` of the hits at ``rows`` ``(m,)`` of ``triangle``, ``p`` and ``t``
    into ``lead`` ``(m,)`` (its first ``k`` entries) and ``share`` ``(m,)``; returns ``k``."""
    m = rows.shape[0]
    whole = m - m % 16
    source = np.arange(m)  # the hit whose lighting each hit reads
    for j in range(whole):
        # even hits of the second row of 8 read the hit 8 before, odd hits the one before
        # (or what that one reads), where both lie on one triangle, close enough
        c = j % 16
        if c % 2 == 1:
            before = j - 1
        elif c >= 8:
            before = j - 8
        else:
            continue
        a, b = rows[before], rows[j]
        if triangle[a] != triangle[b]:
            continue
        d0, d1, d2 = p[0, a] - p[0, b], p[1, a] - p[1, b], p[2, a] - p[2, b]
        gap = _f(0.0) + d0 * d0
        gap += d1 * d1
        gap += d2 * d2
        reach = t[b] * _f(_PAIR_REACH) + _f(0.01)
        if gap < reach * reach:
            source[j] = source[before]
    k = 0
    for i in range(m):
        if source[i] == i:
            lead[k] = i
            share[i] = k
            k += 1
        else:
            share[i] = share[source[i]]
    return k


def _light_pairs(
    triangle: np.ndarray | None, p: np.ndarray, t: np.ndarray, rows: np.ndarray | None = None
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Which hits share the lighting of a neighbour (:func:`shade`'s steps 1-2).

    Rays come in the camera's tile order (:func:`omnideep.sim.omnicam.tile_order`: 8 x 8
    tiles, row-major inside), so hit ``i + 1`` is mostly the right-hand neighbour of hit
    ``i`` and hit ``i + 8`` the one below. Each odd hit may read the lighting (irradiance,
    shadows, ambient) of the hit before it, and each even hit of an odd row of 8 that of
    the hit 8 before it (so lighting is computed about once per 2 x 2 pixels), where both
    lie on the same triangle within :data:`_PAIR_REACH` of the ray length apart (plus
    1 cm). Lighting varies over metres: one pixel's step apart it differs by well under one
    8-bit level. Highlights and textures stay per hit.

    Args:
        triangle: ``(N,)`` hit triangles (``None``: no sharing).
        p: ``(3, N)`` float32 hit points, metres.
        t: ``(N,)`` float32 ray lengths, metres.
        rows: ``(m,)`` the hits, in order, among the ``N`` rows (default: all of them).

    Returns:
        ``lead`` ``(k,)`` the positions (among the ``m`` hits) of the hits that are lit,
        ascending, and ``share`` ``(m,)`` each hit's position in ``lead``; ``(None, None)``
        where no hit shares.
    """
    rows = np.arange(len(t)) if rows is None else rows
    m = len(rows)
    if triangle is None or m < 16:
        return None, None
    if p.shape != (3, len(t)) or np.shape(triangle) != (len(t),):
        raise ValueError(
            f"_light_pairs needs p (3, {len(t)}) and triangle ({len(t)},), got {p.shape}, {np.shape(triangle)}"
        )
    lead, share = np.empty(m, np.intp), np.empty(m, np.intp)
    k = _pair_sources(
        np.asarray(triangle), np.asarray(p, np.float32), np.asarray(t, np.float32), rows, lead, share
    )
    if k == m:
        return None, None
    return lead[:k], share


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _light(l0, l1, l2, intensity, p0, p1, p2, n0, n1, n2):
    """Unshadowed irradiance at a hit (float32 point ``p`` and normal ``n``) of a light at
    ``l`` of ``intensity``: its contribution and its fall-off alone."""
    d0, d1, d2 = l0 - p0, l1 - p1, l2 - p2
    dist2 = d0 * d0 + d1 * d1 + d2 * d2 + _f(1e-8)
    inv = _f(1.0) / np.sqrt(dist2)
    ndl = max((n0 * d0 + n1 * d1 + n2 * d2) * inv, _f(0.0))
    lobe = max(d2 * inv, _f(0.0)) * _f(0.75) + _f(0.25)  # panels emit downwards
    fall = intensity / (dist2 * _f(1.0 / _FALLOFF**2) + _f(1.0))
    return ndl * fall * lobe, fall


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _irradiance(
    lit, p, n, sem, near0, near1, volume_row, cell_ambient, cell_bounce, lights, visibility,
    geometry, single_light, floor_id, ceiling_id,
    k0, k1, c0, c1, ambient, light, unlit, need,
):
    """Steps 1-2 of :func:`_lighting` for the hits at rows ``lit`` ``(k,)`` of ``p``, ``n``
    ``(3, N)`` and ``sem`` ``(N,)``, with baked shadows (a hit outside the baked maps counts
    as visible and is flagged in ``need`` for a shadow ray).

    ``geometry``: float64 ``(origin x, origin y, 1 / resolution, cols, rows, levels,
    floor_offset)``. Outputs ``(k,)``: the two lights ``k0, k1``, their shadowed
    contributions ``c0, c1``, the ``ambient``, the total ``light`` and what it is without
    the two lights (``unlit``: bounce and ambient)."""
    ox, oy, inv_res = _f(geometry[0]), _f(geometry[1]), _f(geometry[2])
    cols, rows, levels, floor_offset = int(geometry[3]), int(geometry[4]), int(geometry[5]), int(geometry[6])
    nudge = _f(_NUDGE)
    top = _f(levels - 1.001)
    for q in range(lit.shape[0]):
        r = lit[q]
        p0, p1, p2 = p[0, r], p[1, r], p[2, r]
        n0, n1, n2 = n[0, r], n[1, r], n[2, r]
        # 1. the map cell the surface faces: its region's ambient and two nearest lights
        j = min(max(int((n1 * nudge + p1 - oy) * inv_res), 0), rows - 1)
        i = min(max(int((n0 * nudge + p0 - ox) * inv_res), 0), cols - 1)
        cell = j * cols + i
        a, b = near0[cell], near1[cell]
        ca, fa = _light(lights[0, a], lights[1, a], lights[2, a], lights[3, a], p0, p1, p2, n0, n1, n2)
        cb, fb = _light(lights[0, b], lights[1, b], lights[2, b], lights[3, b], p0, p1, p2, n0, n1, n2)
        if single_light:
            cb = _f(0.0)
        # 2. shadows: baked on the floor and along walls and furniture sides (interpolated
        #    between two levels); elsewhere (table tops, seats, shelves) one shadow ray
        s = sem[r]
        floor = s == floor_id
        vrow = volume_row[cell]
        in_volume = vrow >= 0 and not floor
        va = vb = _f(1.0)
        if floor or in_volume:
            zl = min(max(p2 * _f(1.0 / _VOLUME_DZ) - _f(0.5), _f(0.0)), top)
            level = int(zl)
            if floor:
                at, frac = cell + floor_offset, _f(0.0)
            else:
                at, frac = vrow * levels + level, zl - _f(level)
            va = visibility[at, 0] + (visibility[at, 2] - visibility[at, 0]) * frac
            vb = visibility[at, 1] + (visibility[at, 3] - visibility[at, 1]) * frac
        else:
            need[q] = ca + cb > _f(1e-4) and s != ceiling_id
        # light bounced off the floor reaches surfaces facing down (ceilings, undersides) most
        base = (n2 * _f(-0.5) + _f(0.5)) * cell_bounce[cell] * (fa + fb) + cell_ambient[cell]
        ca *= va
        cb *= vb
        k0[q], k1[q], c0[q], c1[q] = a, b, ca, cb
        ambient[q], unlit[q] = cell_ambient[cell], base
        light[q] = base + ca + cb


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _shadow_segments(rows, p, n, lights, k0, k1, c0, c1, jitter, out):
    """Shadow rays ``out`` ``(s, 6)`` (:meth:`Scene.occluded_segments` rows) of the hits at
    ``rows`` ``(s,)`` of ``p``, ``n`` ``(3, N)``: from 2 mm off the surface towards a point
    of the dominant light's panel, ``jitter`` ``(2, s)`` metres off its centre, 1 mm short
    of either end (``k0 .. c1``: :func:`_irradiance`'s outputs for those hits)."""
    eps = _f(1e-3)
    for q in range(rows.shape[0]):
        r = rows[q]
        k = k1[q] if c1[q] > c0[q] else k0[q]
        seg = np.empty(6, np.float32)
        for axis in range(3):
            start = n[axis, r] * _f(2e-3) + p[axis, r]
            target = lights[axis, k]
            if axis < 2:
                target += jitter[axis, q]
            seg[axis] = start
            seg[3 + axis] = target - start
        dist = np.sqrt(seg[3] * seg[3] + seg[4] * seg[4] + seg[5] * seg[5]) + _f(1e-6)
        scale = max(dist - _f(2.0) * eps, _f(0.0)) / dist
        step_in = eps / dist
        for axis in range(3):
            out[q, axis] = seg[axis] + seg[3 + axis] * step_in
            out[q, 3 + axis] = seg[3 + axis] * scale


def _lighting(
    building: Building,
    c: _ShadingCache,
    p: np.ndarray,
    n: np.ndarray,
    sem: np.ndarray,
    lit: np.ndarray,
    rng: np.random.Generator,
):
    """Irradiance of the hits at rows ``lit`` ``(k,)`` of ``p``, ``n`` (``(3, N)`` float32)
    and ``sem`` ``(N,)``, shadows and ambient included (:func:`shade`'s steps 1-2): ``light``
    (k,), the two lights ``k0, k1`` (k,) and their shadowed contributions ``c0, c1`` (k,),
    and the ``ambient`` (k,)."""
    m = len(lit)
    k0, k1 = np.empty(m, np.int16), np.empty(m, np.int16)
    c0, c1, ambient, light, unlit = (np.empty(m, np.float32) for _ in range(5))
    need = np.zeros(m, bool)
    cells = c.cells
    _irradiance(
        lit, p, n, sem, cells["near0"], cells["near1"], cells["row"], cells["ambient"],
        cells["bounce"], c.lights_planar, c.visibility, c.geometry, c.single_light,
        SEMANTIC.index("floor"), SEMANTIC.index("ceiling"),
        k0, k1, c0, c1, ambient, light, unlit, need,
    )
    need = np.flatnonzero(need)
    if need.size:
        # one ray towards a random point of the dominant light's panel (soft shadow edges);
        # its visibility stands for both lights
        jitter = rng.uniform(-_PANEL_HALF, _PANEL_HALF, (2, need.size)).astype(np.float32)
        rays = np.empty((need.size, 6), np.float32)
        _shadow_segments(
            np.take(lit, need), p, n, c.lights_planar, np.take(k0, need), np.take(k1, need),
            np.take(c0, need), np.take(c1, need), jitter, rays,
        )
        dark = need[building.current_scene().occluded_segments(rays)]
        light[dark] = unlit[dark]
        c0[dark] = 0.0
        c1[dark] = 0.0
    return light, k0, k1, c0, c1, ambient


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _radiance(
    rows, share, p, mat, sem, directions, base, gloss, shininess, emission, lights, wall,
    light, k0, k1, c0, c1, ambient, floor_id, out,
):
    """:func:`shade`'s radiance of the hits at ``rows`` ``(m,)``: their albedo in ``out``
    ``(3, N)`` times the lighting of the lit hit ``share`` ``(m,)`` points to (``light ..
    ambient``: :func:`_lighting`'s), plus the highlights and sheen of glossy floors; lit
    ceiling panels emit (``base .. emission``: :class:`_MaterialArrays` columns)."""
    for j in range(rows.shape[0]):
        r = rows[j]
        q = share[j]
        m = mat[r]
        if emission[m] > 0:  # 4. lit ceiling panels emit
            e = emission[m]
            out[0, r], out[1, r], out[2, r] = base[0, m] * e, base[1, m] * e, base[2, m] * e
            continue
        lq = light[q]
        rad = (out[0, r] * lq, out[1, r] * lq, out[2, r] * lq)
        g = gloss[m]
        if g > _f(_MIN_GLOSS) and sem[r] == floor_id:
            # 3. glossy floors: highlights of both lights (their reflections on polished
            #    floors) and a Fresnel sheen mirroring the region's walls at grazing angles
            p0, p1, p2 = p[0, r], p[1, r], p[2, r]
            w0, w1, w2 = -directions[r, 0], -directions[r, 1], -directions[r, 2]
            s = shininess[m]
            spec = _f(0.0)
            for which in range(2):
                k, cc = (k0[q], c0[q]) if which == 0 else (k1[q], c1[q])
                h0, h1, h2 = lights[0, k] - p0, lights[1, k] - p1, lights[2, k] - p2
                inv = _f(1.0) / np.sqrt(h0 * h0 + h1 * h1 + h2 * h2 + _f(1e-8))
                h0, h1, h2 = h0 * inv + w0, h1 * inv + w1, h2 * inv + w2
                ndh = h2 / (np.sqrt(h0 * h0 + h1 * h1 + h2 * h2) + _f(1e-6))
                if ndh > _f(_SPEC_CUTOFF):
                    spec += cc * ndh**s * (s + _f(8.0)) * _f(1 / 8)
            x = _f(1.0) - min(max(w2, _f(0.0)), _f(1.0))
            x2 = x * x
            sheen = (_f(0.04) + _f(0.96) * x2 * x2 * x) * ambient[q] * _f(_SHEEN)
            spec *= g
            sheen *= g
            rad = (
                rad[0] + (spec + sheen * wall[0]),
                rad[1] + (spec + sheen * wall[1]),
                rad[2] + (spec + sheen * wall[2]),
            )
        out[0, r], out[1, r], out[2, r] = rad[0], rad[1], rad[2]


def shade(
    building: Building,
    hits: Hits,
    origins: np.ndarray,
    directions: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """Linear RGB radiance of the surfaces a batch of rays hit.

    The first call on a building bakes its shadow maps (one-off, a few hundred ms for a
    default building); later calls cost a few ms per 50k rays on one core. Hits that come
    with their triangles (``hits.triangle``, as :meth:`Scene.cast` gives them) in a camera's
    tile order share their lighting within 2 x 2 pixel squares (:func:`_light_pairs`);
    without triangles every hit is lit on its own.

    Args:
        building: the world the rays were cast in (shadow rays go to its
            :meth:`Building.current_scene`, the scene and thread setting last asked for).
        hits: :meth:`Scene.cast` of ``origins, directions``.
        origins: ``(N, 3)`` ray origins, metres.
        directions: ``(N, 3)`` unit ray directions.
        rng: draws the point of the light panel a hit outside the baked shadow maps (table
            tops, seats, shelves) casts its one shadow ray to (soft shadow edges).

    Returns:
        ``(N, 3)`` float32 linear RGB radiance (a view of planar ``(3, N)`` rows), roughly in
        [0, 1] (highlights and lit panels exceed 1); misses are black.
    """
    n_rays = len(hits.t)
    if np.shape(origins) != (n_rays, 3) or np.shape(directions) != (n_rays, 3):
        raise ValueError(
            f"shade: need origins and directions of shape ({n_rays}, 3) to match the hits, "
            f"got {np.shape(origins)} and {np.shape(directions)}"
        )
    out = np.zeros((3, n_rays), np.float32)
    rows = np.flatnonzero(hits.hit)
    if rows.size == 0:
        return out.T

    def planar(a: np.ndarray) -> np.ndarray:  # (N, 3) -> (3, N) contiguous rows
        return np.ascontiguousarray(np.asarray(a, np.float32).T)  # free for Scene.cast's hits

    c = _shading_cache(building)
    tab = c.table
    p, n = planar(hits.point), planar(hits.normal)  # (3, N)
    mat = np.asarray(hits.material)
    sem = np.asarray(hits.semantic)
    if int(mat.max()) >= len(tab.family):
        raise ValueError(f"shade: a hit's material is not in the building's {len(tab.family)} materials")
    # 1-2. lighting: irradiance, shadows and ambient, shared by neighbouring hits on one
    #      triangle (_light_pairs)
    lead, share = _light_pairs(hits.triangle, p, np.asarray(hits.t, np.float32), rows)
    if lead is None:
        lead = share = np.arange(rows.size)
    light, k0, k1, c0, c1, ambient = _lighting(building, c, p, n, sem, np.take(rows, lead), rng)
    # 3-4. albedo, highlights and emission per hit
    _albedo_rows(
        _WHITE, _SMOOTH, tab.family, tab.base, tab.accent, tab.scale, tab.axis, rows, mat, p, n, out
    )
    _radiance(
        rows, share, p, mat, sem, np.asarray(directions, np.float32), tab.base, tab.gloss,
        tab.shininess, tab.emission, c.lights_planar, c.wall, light, k0, k1, c0, c1, ambient,
        SEMANTIC.index("floor"), out,
    )
    return out.T
