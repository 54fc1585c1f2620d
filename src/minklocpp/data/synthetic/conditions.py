"""Traversal conditions: what changes for the camera (light, weather) and for the LiDAR (weather).

A condition is a frozen dataclass of numbers; :data:`CONDITIONS` maps the names used in the
generator config (``conditions: [day, night, ...]``) to them. Add a condition by adding an entry.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Condition:
    """Lighting, weather and sensor effects of one traversal.

    Camera (colours are linear RGB in [0, 1]):
        sky_top, sky_horizon: sky gradient; cloudiness: contrast of the cloud texture on the sky.
        ambient: diffuse sky light on every surface; sun: directional light strength;
        sun_azimuth_deg (0 = east, counter-clockwise), sun_elevation_deg.
        tint: per-channel colour cast; exposure: global gain; saturation: 1 = unchanged.
        fog_colour, fog_distance_m: exponential haze (``exp(-r / fog_distance_m)`` of the colour survives).
        headlights: strength of the vehicle's headlights (falls off with the squared distance).
        headlight_aim: elevation of the beam centre below the horizon (radians; about 0.08 lights the road
            some 20 m ahead, a low beam's 0.2 the road from a few metres on); headlight_width,
            headlight_height: angular half-widths of the beam (radians, Gaussian);
            headlight_falloff_m: the distance at which the light has halved (``1 / (1 + (d / falloff)^2)``).
        lamps: strength of street-lamp light pools; lamp_glow: brightness of the lamp heads.
        lit_windows: fraction of windows lit from inside (emissive).
        wet: darkens and smooths the road (rain).
        snow_cover: fraction of snow on the ground and on tree crowns.
        noise_std: Gaussian sensor noise (std, in [0, 1] units); blur_px: box-blur radius in pixels.
        rain_streaks: number of rain streaks per image; drops: lens drops per image; snowflakes: per image.
        hours: (first, last) hour of the day (UTC) a traversal in this condition may start at.
    LiDAR:
        lidar_dropout: probability that a return is lost.
        lidar_near: probability per beam of a spurious return from a raindrop / snowflake, at a
            range uniform in ``lidar_near_range_m``.
    """

    sky_top: tuple[float, float, float]
    sky_horizon: tuple[float, float, float]
    cloudiness: float
    ambient: float
    sun: float
    sun_azimuth_deg: float
    sun_elevation_deg: float
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    exposure: float = 1.0
    saturation: float = 1.0
    fog_colour: tuple[float, float, float] = (0.8, 0.85, 0.9)
    fog_distance_m: float = 300.0
    headlights: float = 0.0
    headlight_aim: float = 0.08
    headlight_width: float = 0.5
    headlight_height: float = 0.2
    headlight_falloff_m: float = 9.0
    lamps: float = 0.0
    lamp_glow: float = 0.0
    lit_windows: float = 0.0
    wet: float = 0.0
    snow_cover: float = 0.0
    noise_std: float = 0.01
    blur_px: int = 0
    rain_streaks: int = 0
    drops: int = 0
    snowflakes: int = 0
    hours: tuple[int, int] = (9, 16)
    lidar_dropout: float = 0.0
    lidar_near: float = 0.0
    lidar_near_range_m: tuple[float, float] = (0.5, 4.0)


CONDITIONS: dict[str, Condition] = {
    "day": Condition(
        sky_top=(0.30, 0.52, 0.86),
        sky_horizon=(0.74, 0.84, 0.95),
        cloudiness=0.15,
        ambient=0.55,
        sun=0.6,
        sun_azimuth_deg=-60.0,
        sun_elevation_deg=40.0,
        fog_colour=(0.78, 0.84, 0.92),
        fog_distance_m=300.0,
        hours=(10, 15),
        noise_std=0.012,
    ),
    "overcast": Condition(
        sky_top=(0.62, 0.64, 0.68),
        sky_horizon=(0.80, 0.80, 0.82),
        cloudiness=0.35,
        ambient=0.8,
        sun=0.08,
        sun_azimuth_deg=-80.0,
        sun_elevation_deg=30.0,
        saturation=0.75,
        fog_colour=(0.78, 0.78, 0.8),
        fog_distance_m=160.0,
        hours=(9, 16),
        noise_std=0.015,
    ),
    "dusk": Condition(
        sky_top=(0.20, 0.20, 0.42),
        sky_horizon=(0.96, 0.58, 0.32),
        cloudiness=0.25,
        ambient=0.32,
        sun=0.35,
        sun_azimuth_deg=165.0,
        sun_elevation_deg=4.0,
        tint=(1.1, 0.86, 0.72),
        exposure=0.85,
        fog_colour=(0.55, 0.42, 0.4),
        fog_distance_m=150.0,
        lamps=0.5,
        lamp_glow=0.8,
        lit_windows=0.15,
        hours=(19, 20),
        noise_std=0.025,
    ),
    "night": Condition(
        sky_top=(0.01, 0.01, 0.03),
        sky_horizon=(0.07, 0.06, 0.09),
        cloudiness=0.05,
        ambient=0.03,
        sun=0.0,
        sun_azimuth_deg=0.0,
        sun_elevation_deg=-20.0,
        tint=(1.0, 0.95, 0.85),
        fog_colour=(0.02, 0.02, 0.03),
        fog_distance_m=70.0,
        headlights=1.6,
        lamps=0.9,
        lamp_glow=1.5,
        lit_windows=0.35,
        hours=(22, 23),
        noise_std=0.035,
    ),
    "rain": Condition(
        sky_top=(0.42, 0.44, 0.48),
        sky_horizon=(0.58, 0.60, 0.62),
        cloudiness=0.4,
        ambient=0.55,
        sun=0.0,
        sun_azimuth_deg=0.0,
        sun_elevation_deg=30.0,
        exposure=0.78,
        saturation=0.7,
        fog_colour=(0.5, 0.52, 0.55),
        fog_distance_m=70.0,
        wet=1.0,
        hours=(8, 17),
        noise_std=0.03,
        blur_px=1,
        rain_streaks=60,
        drops=5,
        lidar_dropout=0.15,
        lidar_near=0.04,
        lidar_near_range_m=(0.4, 4.0),
    ),
    "snow": Condition(
        sky_top=(0.78, 0.80, 0.84),
        sky_horizon=(0.88, 0.89, 0.91),
        cloudiness=0.2,
        ambient=0.85,
        sun=0.1,
        sun_azimuth_deg=-70.0,
        sun_elevation_deg=15.0,
        saturation=0.8,
        fog_colour=(0.85, 0.86, 0.88),
        fog_distance_m=90.0,
        snow_cover=0.85,
        hours=(10, 14),
        noise_std=0.02,
        snowflakes=220,
        lidar_dropout=0.03,
        lidar_near=0.02,
        lidar_near_range_m=(1.0, 15.0),
    ),
    # --- conditions of the seasons variant (data=synthetic_seasons, issue 32); the standard town uses none of them
    "dawn": Condition(
        sky_top=(0.34, 0.40, 0.62),
        sky_horizon=(0.98, 0.74, 0.56),
        cloudiness=0.2,
        ambient=0.38,
        sun=0.4,
        sun_azimuth_deg=10.0,
        sun_elevation_deg=6.0,
        tint=(1.08, 0.94, 0.84),
        exposure=0.9,
        fog_colour=(0.72, 0.62, 0.6),
        fog_distance_m=120.0,
        lamps=0.3,
        lamp_glow=0.6,
        lit_windows=0.1,
        hours=(6, 7),
        noise_std=0.02,
    ),
    # night as a camera sees it from a car: the low beam lights the road and kerbs from a few metres to some
    # 30 m ahead, beyond it only lamp heads, a few lit windows and weak lamp pools; high gain, so more noise
    "night_headlights": Condition(
        sky_top=(0.005, 0.005, 0.015),
        sky_horizon=(0.03, 0.025, 0.04),
        cloudiness=0.03,
        ambient=0.012,
        sun=0.0,
        sun_azimuth_deg=0.0,
        sun_elevation_deg=-20.0,
        tint=(1.0, 0.92, 0.78),
        fog_colour=(0.01, 0.01, 0.015),
        fog_distance_m=45.0,
        headlights=2.6,
        headlight_aim=0.22,
        headlight_width=0.6,
        headlight_height=0.25,
        headlight_falloff_m=13.0,
        lamps=0.3,
        lamp_glow=1.4,
        lit_windows=0.08,
        hours=(22, 23),
        noise_std=0.06,
    ),
    # the same night in rain: a wet road, streaks and drops on the lens; the LiDAR loses returns to the water
    # and sees spurious near returns from the drops (as "rain")
    "night_rain": Condition(
        sky_top=(0.005, 0.005, 0.015),
        sky_horizon=(0.03, 0.025, 0.04),
        cloudiness=0.03,
        ambient=0.012,
        sun=0.0,
        sun_azimuth_deg=0.0,
        sun_elevation_deg=-20.0,
        tint=(1.0, 0.92, 0.78),
        fog_colour=(0.01, 0.01, 0.015),
        fog_distance_m=35.0,
        wet=1.0,
        headlights=2.6,
        headlight_aim=0.22,
        headlight_width=0.6,
        headlight_height=0.25,
        headlight_falloff_m=13.0,
        lamps=0.3,
        lamp_glow=1.4,
        lit_windows=0.08,
        hours=(22, 23),
        noise_std=0.07,
        blur_px=1,
        rain_streaks=60,
        drops=5,
        lidar_dropout=0.15,
        lidar_near=0.04,
        lidar_near_range_m=(0.4, 4.0),
    ),
}
