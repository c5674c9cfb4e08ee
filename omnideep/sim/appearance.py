"""What the world looks like: styles, materials, procedural textures, lights and shading.

A *style* is a named look (floor/wall/door texture families and a colour palette per kind
of surface). A building draws its :class:`Material` s from its style with the building's
seed (:class:`MaterialTable`); :attr:`omnideep.sim.scene.MeshPart.material` indexes that
table. :func:`shade` turns the hits of a batch of rays into linear RGB radiance:

1. **albedo**: each material's texture family is a function of the 3D hit point and its
   normal, evaluated vectorised (tiles with grout, wood planks, carpet, speckled linoleum,
   concrete, paint, brick, panels, wood grain, brushed metal, posters, ...);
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

Styles: :data:`TRAIN_STYLES` (``office``, ``lab``, ``school``) and :data:`HELD_OUT_STYLES`
(``hospital``, ``warehouse``, the shift split). The two groups share no texture family and no
palette colour (tests/sim/test_appearance.py checks both).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING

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


def _hash(i: np.ndarray, j: np.ndarray, salt: int = 0) -> np.ndarray:
    """Per-cell pseudo-random numbers in [0, 1) from integer-valued cell indices ``i, j``
    (a periodic white-noise table, period 1024 cells)."""
    ii = (i.astype(np.int32) + salt * 131) & _LUT_MASK
    jj = (j.astype(np.int32) + salt * 71) & _LUT_MASK
    return np.take(_WHITE, (jj << _LUT_BITS) | ii)


def _value_noise(u: np.ndarray, v: np.ndarray, salt: int = 0) -> np.ndarray:
    """Smooth noise in [0, 1) with unit feature size (a smoothstep-interpolated lattice
    baked into a table, sampled at 1/16 of a feature)."""
    ii = ((u * _SMOOTH_TEXELS).astype(np.int32) + salt * 131) & _LUT_MASK
    jj = ((v * _SMOOTH_TEXELS).astype(np.int32) + salt * 71) & _LUT_MASK
    return np.take(_SMOOTH, (jj << _LUT_BITS) | ii)


def _mix(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    return a + (b - a) * w


class _Texel:
    """What a texture function sees for its hits (all arrays with ``n`` rows).

    ``u`` (metres along the surface: x or y), ``v`` (y on floors, z on walls), ``z`` (height of
    the hit point, metres), ``horizontal`` (bool: floor/ceiling/table tops) and ``salt`` (int:
    the material index, which decorrelates materials) are given; the material's ``base`` and
    ``accent`` colours (``(3, n)`` planar RGB), ``scale`` and ``axis`` (0/1: the orientation of
    planks on floors) are gathered on first use (most families read few of them).
    """

    def __init__(
        self,
        table: _MaterialArrays,
        salt: np.ndarray,
        u: np.ndarray,
        v: np.ndarray,
        z: np.ndarray,
        horizontal: np.ndarray,
    ) -> None:
        self.table, self.salt = table, salt
        self.u, self.v, self.z, self.horizontal = u, v, z, horizontal

    @functools.cached_property
    def base(self) -> np.ndarray:
        return np.take(self.table.base, self.salt, axis=1)

    @functools.cached_property
    def accent(self) -> np.ndarray:
        return np.take(self.table.accent, self.salt, axis=1)

    @functools.cached_property
    def scale(self) -> np.ndarray:
        return np.take(self.table.scale, self.salt)

    @functools.cached_property
    def axis(self) -> np.ndarray:
        return np.take(self.table.axis, self.salt)


def _tex_plain(t: _Texel) -> np.ndarray:
    return t.base


def _tex_paint(t: _Texel) -> np.ndarray:
    n = _value_noise(t.u * 1.7, t.v * 1.7, 3)
    return t.base * (0.95 + 0.08 * n)


def _grid(u: np.ndarray, v: np.ndarray, su: np.ndarray, sv: np.ndarray):
    """Cell indices and in-cell offsets (metres) of a grid of ``su x sv`` cells."""
    iu, iv = np.floor(u / su), np.floor(v / sv)
    return iu, iv, u - iu * su, v - iv * sv


def _tex_tiles(t: _Texel) -> np.ndarray:
    iu, iv, fu, fv = _grid(t.u, t.v, t.scale, t.scale)
    g = np.float32(0.006)  # grout width, metres
    grout = (fu < g) | (fv < g)
    tone = 0.9 + 0.18 * _hash(iu, iv, 7)
    checker = ((iu + iv) % 2 == 0) & (t.salt % 3 == 0)  # some tile floors alternate colours
    col = np.where(checker, t.base * 0.8, t.base) * tone
    return np.where(grout, t.accent, col)


def _tex_planks(t: _Texel) -> np.ndarray:
    turn = t.horizontal & (t.axis == 1)  # planks along y instead of x
    pu, pv = np.where(turn, t.v, t.u), np.where(turn, t.u, t.v)
    w = t.scale
    row = np.floor(pv / w)
    length = w * 9.0
    shift = _hash(row, row, 11) * length
    col = np.floor((pu + shift) / length)
    tone = _hash(row, col, 5)
    grain = 0.5 + 0.5 * np.sin(pu * 23.0 + 6.0 * np.sin(pv * 31.0 + row))
    seam = ((pv - row * w) < 0.004) | (((pu + shift) - col * length) < 0.006)
    col_rgb = _mix(t.base, t.accent, 0.55 * tone + 0.25 * grain)
    return np.where(seam, t.accent * 0.5, col_rgb)


def _tex_carpet(t: _Texel) -> np.ndarray:
    fine = _hash(np.floor(t.u * 250.0), np.floor(t.v * 250.0), 2)
    tile = _hash(np.floor(t.u / t.scale), np.floor(t.v / t.scale), 9)
    w = 0.45 * fine + 0.25 * tile
    return _mix(t.base, t.accent, w) * (0.9 + 0.1 * fine)


def _tex_ceiling_tiles(t: _Texel) -> np.ndarray:
    _, _, fu, fv = _grid(t.u, t.v, t.scale, t.scale)
    bar = (fu < 0.025) | (fv < 0.025)
    dots = _hash(np.floor(t.u * 120.0), np.floor(t.v * 120.0), 4) > 0.85
    col = t.base * np.where(dots, 0.85, 1.0)
    return np.where(bar, t.accent, col)


def _tex_panels(t: _Texel) -> np.ndarray:
    _, _, fu, _ = _grid(t.u, t.v, t.scale, t.scale)
    seam = fu < 0.01
    wainscot = t.z < 0.9
    rail = (t.z > 0.9) & (t.z < 0.95)
    col = np.where(wainscot, t.accent, t.base)
    col = np.where(rail, t.accent * 0.6, col)
    return np.where((seam & ~t.horizontal), col * 0.6, col)


def _tex_wood_grain(t: _Texel) -> np.ndarray:
    along = np.where(t.horizontal, t.u, t.v)
    across = np.where(t.horizontal, t.v, t.u)
    grain = 0.5 + 0.5 * np.sin(across / t.scale + 2.5 * np.sin(along * 2.1 + across * 3.0))
    return _mix(t.base, t.accent, 0.6 * grain)


def _tex_poster_blocks(t: _Texel) -> np.ndarray:
    iu, iv, _, _ = _grid(t.u, t.v, t.scale, t.scale * 1.3)
    h = _hash(iu, iv, 13)
    col = np.where((h < 0.4), t.base, np.where((h < 0.7), t.accent, 0.85))
    return col.astype(np.float32)


def _tex_linoleum(t: _Texel) -> np.ndarray:
    s = _hash(np.floor(t.u * 300.0), np.floor(t.v * 300.0), 17)
    n = _value_noise(t.u * 0.8, t.v * 0.8, 19)
    col = t.base * (0.94 + 0.1 * n)
    col = np.where((s > 0.86), t.accent, col)
    return np.where((s > 0.96), 0.9 - 0.3 * t.accent, col)


def _tex_concrete(t: _Texel) -> np.ndarray:
    n = 0.6 * _value_noise(t.u * 1.3, t.v * 1.3, 23) + 0.4 * _value_noise(t.u * 7.0, t.v * 7.0, 29)
    speck = _hash(np.floor(t.u * 200.0), np.floor(t.v * 200.0), 31)
    _, _, fu, fv = _grid(t.u, t.v, t.scale, t.scale)
    joint = ((fu < 0.01) | (fv < 0.01)) & t.horizontal
    col = _mix(t.accent, t.base, 0.35 + 0.65 * n) * (0.93 + 0.1 * speck)
    return np.where(joint, t.accent * 0.5, col)


def _tex_brick(t: _Texel) -> np.ndarray:
    bw = t.scale
    bh = bw * 0.3
    row = np.floor(t.v / bh)
    u = t.u + (row % 2) * bw * 0.5
    col = np.floor(u / bw)
    mortar = ((t.v - row * bh) < 0.01) | ((u - col * bw) < 0.01)
    tone = 0.8 + 0.35 * _hash(row, col, 37)
    return np.where(mortar, t.accent, t.base * tone)


def _tex_banded(t: _Texel) -> np.ndarray:
    band = (t.z > t.scale) & (t.z < t.scale + 0.18) & ~t.horizontal
    skirting = (t.z < 0.12) & ~t.horizontal
    col = np.where(band, t.accent, t.base)
    return np.where(skirting, t.accent * 0.5, col)


def _tex_brushed(t: _Texel) -> np.ndarray:
    streak = _hash(np.floor(t.v * 400.0), np.floor(t.u * 3.0), 41)
    kick = (t.z < 0.25) & ~t.horizontal
    col = t.base * (0.88 + 0.14 * streak)
    return np.where(kick, t.accent, col)


def _tex_mottled(t: _Texel) -> np.ndarray:
    n = _value_noise(t.u * 4.0, t.v * 4.0 + t.z * 4.0, 43)
    return _mix(t.base, t.accent, 0.5 * n)


def _tex_poster_stripes(t: _Texel) -> np.ndarray:
    s = np.floor((t.u + t.v) / t.scale) % 3
    return np.where((s == 0), t.base, np.where((s == 1), t.accent, 0.08)).astype(np.float32)


_TEXTURES: dict[Family, Callable[[_Texel], np.ndarray]] = {
    _F.PLAIN: _tex_plain,
    _F.PAINT: _tex_paint,
    _F.TILES: _tex_tiles,
    _F.PLANKS: _tex_planks,
    _F.CARPET: _tex_carpet,
    _F.CEILING_TILES: _tex_ceiling_tiles,
    _F.PANELS: _tex_panels,
    _F.WOOD_GRAIN: _tex_wood_grain,
    _F.POSTER_BLOCKS: _tex_poster_blocks,
    _F.LINOLEUM: _tex_linoleum,
    _F.CONCRETE: _tex_concrete,
    _F.BRICK: _tex_brick,
    _F.BANDED: _tex_banded,
    _F.BRUSHED: _tex_brushed,
    _F.MOTTLED: _tex_mottled,
    _F.POSTER_STRIPES: _tex_poster_stripes,
}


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
    planar = _albedo(
        _MaterialArrays.of(materials),
        material,
        np.ascontiguousarray(point.T),
        np.ascontiguousarray(normal.T),
    )
    return np.ascontiguousarray(planar.T)


def _albedo(
    table: _MaterialArrays, material: np.ndarray, p: np.ndarray, n: np.ndarray
) -> np.ndarray:
    """:func:`albedo` from planar ``(3, m)`` points ``p`` and normals ``n``, as planar
    ``(3, m)`` RGB."""
    m = len(material)
    # surface coordinates: floors/ceilings/tops use (x, y); walls (horizontal, z)
    horizontal = np.abs(n[2]) > 0.5
    u = np.where(horizontal | (np.abs(n[0]) <= np.abs(n[1])), p[0], p[1])
    v = np.where(horizontal, p[1], p[2])
    z = p[2]
    fam = np.take(table.family, material)
    out = np.empty((3, m), np.float32)
    if m == 0:
        return out
    lo, hi = int(fam.min()), int(fam.max())
    if lo == hi:
        out[:] = _TEXTURES[Family(lo)](_Texel(table, material, u, v, z, horizontal))
        np.clip(out, 0.0, 1.0, out=out)
        return out
    # sort the hits by family once; each family then works on a contiguous slice
    order = np.argsort(fam, kind="stable")
    ends = np.searchsorted(np.take(fam, order), np.arange(lo, hi + 2))
    material = np.take(material, order)
    u, v, z, horizontal = (np.take(x, order) for x in (u, v, z, horizontal))
    for f in range(lo, hi + 1):
        a, b = ends[f - lo], ends[f - lo + 1]
        if a < b:
            texel = _Texel(table, material[a:b], u[a:b], v[a:b], z[a:b], horizontal[a:b])
            out[:, a:b] = _TEXTURES[Family(f)](texel)
    np.clip(out, 0.0, 1.0, out=out)
    inverse = np.empty_like(order)
    inverse[order] = np.arange(m, dtype=order.dtype)
    return np.take(out, inverse, axis=1)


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
    )
    building._cache["shading"] = cache
    return cache


def _light(c: _ShadingCache, k: np.ndarray, p: np.ndarray, n: np.ndarray):
    """Unshadowed irradiance of light ``k`` per hit (``p``, ``n``: (3, m) component rows):
    (contribution (m,), offset to the light (3, m) and its inverse length (m,), fall-off
    alone (m,))."""
    light = np.take(c.lights_planar, k, axis=1)  # (4, m) rows: position and intensity
    d = light[:3]
    d -= p
    dist2 = d[0] * d[0]
    dist2 += d[1] * d[1]
    dist2 += d[2] * d[2]
    dist2 += np.float32(1e-8)
    inv = np.sqrt(dist2)
    np.divide(np.float32(1.0), inv, out=inv)
    ndl = n[0] * d[0]
    ndl += n[1] * d[1]
    ndl += n[2] * d[2]
    ndl *= inv
    np.maximum(ndl, np.float32(0.0), out=ndl)
    lobe = d[2] * inv  # panels emit downwards
    np.maximum(lobe, np.float32(0.0), out=lobe)
    lobe *= np.float32(0.75)
    lobe += np.float32(0.25)
    dist2 *= np.float32(1.0 / _FALLOFF**2)
    dist2 += np.float32(1.0)
    fall = np.divide(light[3], dist2, out=dist2)
    ndl *= fall
    ndl *= lobe
    return ndl, d, inv, fall


def _light_pairs(
    triangle: np.ndarray | None, p: np.ndarray, t: np.ndarray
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
        triangle: ``(m,)`` hit triangles (``None``: no sharing).
        p: ``(3, m)`` hit points, metres.
        t: ``(m,)`` ray lengths, metres.

    Returns:
        ``lead`` ``(k,)`` the indices of the hits that are lit, ascending, and ``share``
        ``(m,)`` each hit's position in ``lead``; ``(None, None)`` where no hit shares.
    """
    m = len(t)
    whole = m - m % 16  # the hits in whole pairs of rows of 8 (the rest are all lit)
    if triangle is None or whole == 0:
        return None, None

    def close(a: slice, b: slice) -> np.ndarray:  # hits b read hits a: same triangle, near
        same = triangle[a] == triangle[b]
        gap = np.zeros(same.shape, np.float32)
        for k in range(3):
            d = p[k][a] - p[k][b]
            d *= d
            gap += d
        reach = t[b] * np.float32(_PAIR_REACH)
        reach += np.float32(0.01)
        reach *= reach
        same &= gap < reach
        return same

    # both relations over long flat stride-2 slices (numpy's fast loops), reshaped to
    # (whole / 16, 8) with hit 16 j + 2 c (+ 1) at column c
    right = close(slice(0, whole, 2), slice(1, whole, 2)).reshape(-1, 8)  # odd: the one before
    # even hits i = 16 j + 8 + 2 c (c < 4) of a second row read hit i - 8 (columns 4..7 of the
    # shifted slices pair a second row with the next first row: dropped)
    down = np.zeros((whole // 16, 8), bool)
    down.ravel()[: whole // 2 - 4] = close(slice(0, whole - 8, 2), slice(8, whole, 2))
    down = down[:, :4]
    source = np.arange(m)  # the hit whose lighting each hit reads
    src = source[:whole].reshape(-1, 16)
    np.copyto(src[:, 8:16:2], src[:, 0:8:2], where=down)
    np.copyto(src[:, 1::2], src[:, 0::2], where=right)
    lit = np.ones(m, bool)
    rows = lit[:whole].reshape(-1, 16)
    np.logical_not(down, out=rows[:, 8:16:2])
    np.logical_not(right, out=rows[:, 1::2])
    lead = np.flatnonzero(lit)
    if len(lead) == m:
        return None, None
    rank = np.empty(m, np.intp)
    rank[lead] = np.arange(len(lead))
    return lead, np.take(rank, source)


def _lighting(
    building: Building,
    c: _ShadingCache,
    p: np.ndarray,
    n: np.ndarray,
    mat: np.ndarray,
    sem: np.ndarray,
    rng: np.random.Generator,
):
    """Irradiance of hits (``p``, ``n``: (3, m) rows; ``mat``, ``sem``: (m,)), shadows and
    ambient included (:func:`shade`'s steps 1-2): ``light`` (m,), the two lights ``k0, k1``
    (m,) and their shadowed contributions ``c0, c1`` (m,), and the ``ambient`` (m,)."""
    # 1. the map cell the surface faces: its region's ambient and two nearest lights
    rows, cols = c.shape
    inv_res = np.float32(1.0 / c.resolution)
    nudge = np.float32(_NUDGE)
    cell = np.empty(len(mat), np.intp)
    for axis, size, start in ((1, rows, c.origin[1]), (0, cols, c.origin[0])):
        x = n[axis] * nudge
        x += p[axis]
        x -= np.float32(start)
        x *= inv_res
        i = x.astype(np.intp)
        np.clip(i, 0, size - 1, out=i)
        if axis == 1:
            np.multiply(i, cols, out=cell)
        else:
            cell += i
    record = np.take(c.cells, cell)
    k0, k1 = record["near0"], record["near1"]
    c0, l0, i0, f0 = _light(c, k0, p, n)
    c1, l1, i1, f1 = _light(c, k1, p, n)
    if c.single_light:
        c1[:] = 0.0

    # 2. shadows: baked on the floor and along walls and furniture sides; elsewhere (table
    #    tops, seats, shelves, the wall behind a desk) one shadow ray
    floor = sem == SEMANTIC.index("floor")
    ceiling = sem == SEMANTIC.index("ceiling")
    row = record["row"].astype(np.intp)
    in_volume = row >= 0
    in_volume &= ~floor
    zl = p[2] * np.float32(1.0 / _VOLUME_DZ)
    zl -= np.float32(0.5)
    np.clip(zl, np.float32(0.0), np.float32(c.levels - 1.001), out=zl)
    level = zl.astype(np.intp)
    # one table holds the volume then the floor map: index the floor past the volume
    np.maximum(row, 0, out=row)
    at = row * c.levels
    at += level
    floor_at = cell + c.floor_offset
    np.copyto(at, floor_at, where=floor)
    zl -= level  # the fraction of the way to the level above, for linear interpolation
    frac = np.where(in_volume, zl, np.float32(0.0))
    baked = floor | in_volume
    vis = np.take(c.visibility, at, axis=0)  # (m, 4): both lights at the level and above

    def visibility(k: int) -> np.ndarray:
        v = vis[:, k] + (vis[:, 2 + k] - vis[:, k]) * frac
        v[~baked] = 1.0
        return v

    v0, v1 = visibility(0), visibility(1)
    total = c0 + c1
    need_mask = total > np.float32(1e-4)
    need_mask &= ~baked
    need_mask &= ~ceiling
    need = np.flatnonzero(need_mask)
    if need.size:
        # one ray towards a random point of the dominant light's panel (soft shadow edges);
        # its visibility stands for both lights
        k = np.where(c1[need] > c0[need], k1[need], k0[need])
        jitter = rng.uniform(-_PANEL_HALF, _PANEL_HALF, (2, need.size)).astype(np.float32)
        rays = np.empty((need.size, 6), np.float32)  # (origin, offset to the target) rows
        targets = np.take(c.lights, k, axis=0)
        for axis in range(3):
            start = np.take(n[axis], need)
            start *= np.float32(2e-3)
            start += np.take(p[axis], need)
            target = targets[:, axis].copy()
            if axis < 2:
                target += jitter[axis]
            rays[:, axis] = start
            rays[:, 3 + axis] = target - start
        seg = rays[:, 3:]
        dist = np.sqrt(seg[:, 0] * seg[:, 0] + seg[:, 1] * seg[:, 1] + seg[:, 2] * seg[:, 2])
        dist += np.float32(1e-6)
        # Scene.occluded's segment: from 1 mm past the start to 1 mm short of the target
        eps = np.float32(1e-3)
        scale = np.maximum(dist - 2 * eps, np.float32(0.0))
        scale /= dist
        step_in = eps / dist
        for axis in range(3):
            rays[:, axis] += rays[:, 3 + axis] * step_in
            rays[:, 3 + axis] *= scale
        visible = ~building.current_scene().occluded_segments(rays)
        v0[need] = visible
        v1[need] = visible
    # light bounced off the floor reaches surfaces facing down (ceilings, undersides) most
    bounce = n[2] * np.float32(-0.5)
    bounce += np.float32(0.5)
    bounce *= record["bounce"]
    f0 += f1
    bounce *= f0
    ambient = record["ambient"]
    light = bounce
    light += ambient
    c0 *= v0
    light += c0
    c1v = c1 * v1
    light += c1v
    return light, k0, k1, c0, c1v, ambient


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
    hit = hits.hit
    every = bool(hit.all())
    idx = None if every else np.flatnonzero(hit)
    if not every and idx.size == 0:
        return np.zeros((n_rays, 3), np.float32)

    def take(a: np.ndarray) -> np.ndarray:
        return a if every else np.take(a, idx, axis=0)

    def planar(a: np.ndarray) -> np.ndarray:  # (N, 3) -> (3, m) contiguous rows
        rows = np.ascontiguousarray(np.asarray(a, np.float32).T)  # free for Scene.cast's hits
        return rows if every else np.take(rows, idx, axis=1)

    c = _shading_cache(building)
    tab = c.table
    p, n = planar(hits.point), planar(hits.normal)  # (3, m)
    mat = take(hits.material).astype(np.intp)
    sem = take(hits.semantic)
    alb = _albedo(tab, mat, p, n)  # (3, m)
    # 1-2. lighting: irradiance, shadows and ambient, shared by neighbouring hits on one
    #      triangle (_light_pairs)
    triangle = None if hits.triangle is None else take(hits.triangle)
    lead, share = _light_pairs(triangle, p, take(hits.t))
    if lead is None:
        light, k0, k1, c0, c1, ambient = _lighting(building, c, p, n, mat, sem, rng)
    else:
        light, k0, k1, c0, c1, ambient = _lighting(
            building,
            c,
            np.take(p, lead, axis=1),
            np.take(n, lead, axis=1),
            np.take(mat, lead),
            np.take(sem, lead),
            rng,
        )
        light = np.take(light, share)
    rad = alb
    rad *= light

    # 3. glossy floors: highlights of both lights (their reflections on polished floors),
    #    per hit, and a Fresnel sheen mirroring the region's walls at grazing angles
    gloss = np.take(tab.gloss, mat)
    shiny = gloss > _MIN_GLOSS
    shiny &= sem == SEMANTIC.index("floor")
    shiny = np.flatnonzero(shiny)
    if shiny.size:
        # (indexing, not np.take: directions may be a strided view, which np.take would copy)
        rows = shiny if every else np.take(idx, shiny)
        view = -np.asarray(np.asarray(directions)[rows], np.float32).T  # (3, s)
        g = gloss[shiny]
        sh = np.take(tab.shininess, mat[shiny])
        q = shiny if lead is None else np.take(share, shiny)  # the lit hit each one reads
        ps = np.take(p, shiny, axis=1)
        spec = np.zeros(shiny.size, np.float32)
        for kk, cc in ((k0, c0), (k1, c1)):  # cc: the shadowed contribution
            h = np.take(c.lights_planar[:3], np.take(kk, q), axis=1)
            h -= ps
            inv = h[0] * h[0] + h[1] * h[1] + h[2] * h[2] + np.float32(1e-8)
            np.sqrt(inv, out=inv)
            np.divide(np.float32(1.0), inv, out=inv)
            h *= inv
            h += view
            ndh = h[2] / (np.sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2]) + np.float32(1e-6))
            hot = np.flatnonzero(ndh > _SPEC_CUTOFF)
            if hot.size:
                s = sh[hot]
                spec[hot] += (
                    np.take(cc, q[hot]) * np.power(ndh[hot], s) * (s + 8.0) * np.float32(1 / 8)
                )
        x = 1.0 - np.clip(view[2], 0.0, 1.0)
        x2 = x * x
        sheen = (0.04 + 0.96 * x2 * x2 * x) * np.take(ambient, q) * np.float32(_SHEEN)
        spec *= g
        sheen *= g
        for k in range(3):  # row by row: numpy's 2D fancy-index updates are 3x slower
            row = rad[k]
            row[shiny] = np.take(row, shiny) + (spec + sheen * c.wall[k])
    # 4. lit ceiling panels emit
    emit = np.take(tab.emission, mat)
    lit = np.flatnonzero(emit > 0)
    if lit.size:
        rad[:, lit] = np.take(tab.base, mat[lit], axis=1) * emit[lit]
    if every:
        return rad.T
    out = np.zeros((3, n_rays), np.float32)
    for k in range(3):
        out[k, idx] = rad[k]
    return out.T
