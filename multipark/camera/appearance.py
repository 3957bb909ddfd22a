"""What a rendered sample looks like: light, exposure, colours and sensor noise, drawn per sample.

Every quantity is drawn from ranges in :class:`AppearanceRanges` by a seeded
``numpy.random.Generator`` that the caller passes in, so the same seed gives the same look and
different samples give different ones (the network must not learn one exact look).
Colours are linear RGB in ``[0, 1]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# common car paints: white, black, silver, grey, red, blue, dark blue, green, beige, yellow
CAR_PAINTS = np.array([[0.92, 0.92, 0.90], [0.06, 0.06, 0.07], [0.70, 0.71, 0.73], [0.38, 0.39, 0.41],
                       [0.65, 0.08, 0.07], [0.12, 0.28, 0.62], [0.07, 0.10, 0.25], [0.13, 0.35, 0.18],
                       [0.74, 0.66, 0.52], [0.90, 0.72, 0.10]])


@dataclass(frozen=True)
class AppearanceRanges:
    """Ranges ``(low, high)`` that each sample's look is drawn from (uniformly unless said)."""

    light_elevation_deg: tuple[float, float] = (35.0, 85.0)  # of the directional light above the floor
    ambient: tuple[float, float] = (0.25, 0.55)  # share of light that reaches every surface
    exposure: tuple[float, float] = (0.75, 1.25)  # global gain
    camera_exposure_sigma: float = 0.06  # each camera's own gain: exposure · (1 + N(0, σ))
    tint_sigma: float = 0.04  # white balance: per-channel gain 1 + N(0, σ)
    falloff_m: tuple[float, float] = (18.0, 60.0)  # light falls to half at this distance from the camera
    vignette: tuple[float, float] = (0.0, 0.35)  # darkening at the edge of the field of view
    noise_sigma: tuple[float, float] = (0.004, 0.03)  # Gaussian sensor noise, share of full scale
    floor_grey: tuple[float, float] = (0.18, 0.55)  # asphalt to light concrete
    floor_texture: tuple[float, float] = (0.0, 0.12)  # amplitude of the floor's brightness pattern
    line_grey: tuple[float, float] = (0.78, 0.95)  # painted markings (white; yellow in yellow_line_share)
    yellow_line_share: float = 0.25
    colour_jitter: float = 0.05  # per-object colour offset, N(0, σ) per channel


@dataclass(frozen=True)
class Appearance:
    """One sample's look."""

    light_dir: np.ndarray  # (3,) unit vector towards the light, world and vehicle frame alike (z up)
    ambient: float
    exposure: float
    camera_gain: np.ndarray  # (C,) each camera's gain, multiplied with ``exposure``
    tint: np.ndarray  # (3,) per-channel gain
    falloff_m: float
    vignette: float
    noise_sigma: float  # share of full scale
    floor_rgb: np.ndarray  # (3,)
    floor_texture: float
    floor_phase: np.ndarray  # (4,) wave numbers [1/m] (2) and phases [rad] (2) of the floor pattern
    line_rgb: np.ndarray  # (3,)
    horizon_rgb: np.ndarray  # (3,) background where a ray hits nothing, at the horizon
    zenith_rgb: np.ndarray  # (3,) ... straight up


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def sample_appearance(rng: np.random.Generator, num_cameras: int,
                      ranges: AppearanceRanges = AppearanceRanges()) -> Appearance:
    """Draw one sample's look.

    Args:
        rng: the sample's generator (its state advances).
        num_cameras: cameras of the rig (each gets its own gain).
        ranges: what is drawn from.
    """
    elev = np.radians(_uniform(rng, ranges.light_elevation_deg))
    azim = rng.uniform(0.0, 2.0 * np.pi)
    light = np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)])
    floor = _uniform(rng, ranges.floor_grey) * (1.0 + rng.normal(0.0, 0.05, 3))
    if rng.random() < ranges.yellow_line_share:
        line = np.array([0.92, 0.75, 0.15]) * rng.uniform(0.85, 1.0)
    else:
        line = np.full(3, _uniform(rng, ranges.line_grey))
    horizon = rng.uniform(0.35, 0.8) * (1.0 + rng.normal(0.0, 0.05, 3))
    zenith = horizon * rng.uniform(0.5, 1.1)
    phase = np.concatenate([rng.uniform(0.3, 1.5, 2), rng.uniform(0.0, 2.0 * np.pi, 2)])
    return Appearance(
        light_dir=light, ambient=_uniform(rng, ranges.ambient), exposure=_uniform(rng, ranges.exposure),
        camera_gain=1.0 + rng.normal(0.0, ranges.camera_exposure_sigma, num_cameras),
        tint=1.0 + rng.normal(0.0, ranges.tint_sigma, 3), falloff_m=_uniform(rng, ranges.falloff_m),
        vignette=_uniform(rng, ranges.vignette), noise_sigma=_uniform(rng, ranges.noise_sigma),
        floor_rgb=np.clip(floor, 0.0, 1.0), floor_texture=_uniform(rng, ranges.floor_texture), floor_phase=phase,
        line_rgb=np.clip(line, 0.0, 1.0), horizon_rgb=np.clip(horizon, 0.0, 1.0), zenith_rgb=np.clip(zenith, 0.0, 1.0),
    )
