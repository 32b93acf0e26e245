"""Depth cameras and how a tool is scanned: the scanner models (published noise fits beside each number)
and the scan spec that ``affordance_core.scans`` renders."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from affordance_core.errors import ToolInputError


@dataclass(frozen=True)
class ScannerModel:
    """A depth camera: pinhole image, depth noise and dropouts.

    Axial noise (m): sigma(z, theta) = sigma_const_m + sigma_quad_per_m * (z - sigma_quad_origin_m)^2
    + sigma_angle_m * (z / 1 m)^sigma_angle_depth_power * theta^2 / (pi/2 - theta)^2, with z the depth (m)
    and theta the incidence angle (rad), the form of Nguyen et al. (2012) and Fankhauser et al. (2015).
    disparity_step_per_m: 1/z is quantised in these steps (structured light); 0 for none.
    lateral_sigma_px: noise across the ray, in pixels. max_incidence_deg: no return beyond it.
    min_width_px: structures narrower in the image lose their pixels (0: none).
    flying_pixel_share: share of depth-edge pixels mixed with the depth behind them.
    noise_correlation_px: the noise is smooth over this many pixels (Gaussian sigma; 0: each pixel its own).
    """

    name: str
    width_px: int
    height_px: int
    focal_px: float
    min_range_m: float
    max_range_m: float
    sigma_const_m: float
    sigma_quad_per_m: float = 0.0
    sigma_quad_origin_m: float = 0.0
    sigma_angle_m: float = 0.0
    sigma_angle_depth_power: float = 0.0
    lateral_sigma_px: float = 0.0
    disparity_step_per_m: float = 0.0
    max_incidence_deg: float = 90.0
    min_width_px: float = 0.0
    flying_pixel_share: float = 0.0
    noise_correlation_px: float = 0.0
    source: str = ""

    def __post_init__(self) -> None:
        where = f"scanner {self.name}"
        if self.width_px < 8 or self.height_px < 8 or not self.focal_px > 0:
            raise ToolInputError(where, "needs an image of at least 8x8 pixels and a positive focal length")
        if not 0 < self.min_range_m < self.max_range_m:
            raise ToolInputError(where, f"range must satisfy 0 < min < max, got {self.min_range_m}-"
                                        f"{self.max_range_m} m")
        if min(self.sigma_const_m, self.sigma_quad_per_m, self.sigma_angle_m, self.lateral_sigma_px,
               self.disparity_step_per_m, self.min_width_px, self.noise_correlation_px) < 0:
            raise ToolInputError(where, "noise and dropout parameters must be non-negative")
        if not 0 < self.max_incidence_deg <= 90:
            raise ToolInputError(where, f"max_incidence_deg must lie in (0, 90], got {self.max_incidence_deg}")
        if not 0 <= self.flying_pixel_share <= 1:
            raise ToolInputError(where, f"flying_pixel_share must lie in [0, 1], got {self.flying_pixel_share}")

    def depth_sigma_m(self, depth_m, incidence_rad=0.0) -> np.ndarray:
        """Axial noise (m) at depth (m) and incidence angle (rad), broadcast."""
        z = np.asarray(depth_m, dtype=np.float64)
        theta = np.clip(np.asarray(incidence_rad, dtype=np.float64), 0.0, np.radians(89.0))
        angle = theta ** 2 / (0.5 * np.pi - theta) ** 2
        return (self.sigma_const_m + self.sigma_quad_per_m * (z - self.sigma_quad_origin_m) ** 2
                + self.sigma_angle_m * z ** self.sigma_angle_depth_power * angle)

    def quantisation_step_m(self, depth_m) -> np.ndarray:
        """Depth step (m) between neighbouring quantised values at depth (m): step(1/z) * z^2."""
        return self.disparity_step_per_m * np.asarray(depth_m, dtype=np.float64) ** 2


STRUCTURED_LIGHT = ScannerModel(
    name="structured_light",
    # Kinect v1 depth image 640x480; focal length 5.45 mm on 9.3 um pixels, i.e. ~585 px (Khoshelham &
    # Elberink, Sensors 12(2):1437, 2012, their calibration). Near mode reaches 0.4 m.
    width_px=640, height_px=480, focal_px=585.0, min_range_m=0.4, max_range_m=4.0,
    # Axial noise of Kinect v1: 1.2 mm + 1.9 mm/m^2 (z - 0.4 m)^2, and a term growing with incidence:
    # 1.3 mm at 0.5 m, 1.9 mm at 1 m head-on (Nguyen, Izadi & Lovell, 3DIMPVT 2012, their fit for
    # 10-60 degrees). Khoshelham & Elberink (2012) report the same quadratic growth (a few mm, ~4 cm at 5 m).
    sigma_const_m=0.0012, sigma_quad_per_m=0.0019, sigma_quad_origin_m=0.4,
    sigma_angle_m=0.0001, sigma_angle_depth_power=-0.5,
    lateral_sigma_px=0.8,  # Nguyen et al. (2012): ~0.8 px across the ray
    # Disparity is measured in 1/8 px on a 7.5 cm baseline: 1/z steps of 1/(8 * 585 px * 0.075 m), which is
    # 0.7 mm at 0.5 m and 2.8 mm at 1 m (Khoshelham & Elberink 2012's depth resolution, 7 cm at 5 m).
    disparity_step_per_m=1.0 / (8 * 585.0 * 0.075),
    max_incidence_deg=75.0,  # assumed: the noise model's angle term passes 3 mm at ~73 degrees
    min_width_px=3.0,  # assumed: the dot pattern is matched in windows of several pixels ...
    noise_correlation_px=1.5,  # ... which neighbouring pixels share, so their errors are alike (assumed)
    source="Kinect v1: Khoshelham & Elberink 2012; Nguyen, Izadi & Lovell 2012",
)

TIME_OF_FLIGHT = ScannerModel(
    name="time_of_flight",
    # Kinect v2 depth image 512x424, 70.6 x 60 degrees: ~365 px focal length; range 0.5-4.5 m (Microsoft).
    width_px=512, height_px=424, focal_px=365.0, min_range_m=0.5, max_range_m=4.5,
    # Axial noise of Kinect v2: 1.5 - 0.5 z + 0.3 z^2 mm (z in m), written as 1.29 mm + 0.3 mm/m^2
    # (z - 0.83 m)^2, nearly flat at 1.3-1.4 mm over 0.5-1 m, plus 0.1 mm z^1.5 theta^2 / (pi/2 - theta)^2
    # (Fankhauser, Bloesch, Rodriguez, Kaestner, Hutter & Siegwart, ICAR 2015).
    sigma_const_m=0.0015 - 0.3e-3 * (0.5 / 0.6) ** 2, sigma_quad_per_m=0.3e-3, sigma_quad_origin_m=0.5 / 0.6,
    sigma_angle_m=0.0001, sigma_angle_depth_power=1.5,
    max_incidence_deg=80.0,  # assumed: ToF keeps returns to steeper angles than structured light
    # Mixed ("flying") pixels at depth edges are ToF's signature fault (Sarbolandi, Lefloch & Kolb, CVIU
    # 139, 2015; Toelgyessy et al., Sensors 21(2):413, 2021); the share of edge pixels is assumed.
    flying_pixel_share=0.3,
    noise_correlation_px=0.5,  # assumed: each pixel measures its own phase; the lens blurs a little
    source="Kinect v2: Fankhauser et al. 2015; Sarbolandi et al. 2015",
)

IDEAL = ScannerModel(
    name="ideal",
    # The structured-light camera's image with none of its faults: hidden-point removal and resampling only.
    width_px=640, height_px=480, focal_px=585.0, min_range_m=0.1, max_range_m=10.0, sigma_const_m=0.0,
    source="no faults: occlusion only",
)

SCANNERS: dict[str, ScannerModel] = {s.name: s for s in (STRUCTURED_LIGHT, TIME_OF_FLIGHT, IDEAL)}
"""Scanner presets by name: ``structured_light`` (Kinect v1-like), ``time_of_flight`` (Kinect v2-like),
``ideal`` (no noise or dropouts)."""


@dataclass(frozen=True)
class ScanSpec:
    """How a tool is scanned.

    scanner: a ``ScannerModel`` or a preset name (see :data:`SCANNERS`).
    n_views: cameras, 1-4, at equal azimuth steps around the tool, all at ``elevation_deg`` (0-90] above
    the table and ``distance_m`` from the centre of the tool's bounding box; ``azimuth_deg`` of the first
    (from the tool's long horizontal axis), seeded when None.
    n_points: the merged scan resampled to exactly this many points (the image is made finer when the
    camera's own resolution gives fewer); None keeps what the camera delivers.
    hole_share: share of the surface (by source points) in ``n_holes`` blobs that return nothing.
    thin_loss: probability that each too-thin structure in the image vanishes (scanners with
    ``min_width_px``). up: the table's normal in the tool's frame; None: the frame axis of least extent.
    seed: seeds every random draw.
    """

    scanner: ScannerModel | str = "structured_light"
    n_views: int = 1
    distance_m: float = 0.7
    elevation_deg: float = 60.0
    azimuth_deg: float | None = None
    n_points: int | None = None
    hole_share: float = 0.02
    n_holes: int = 3
    thin_loss: float = 0.8
    up: tuple[float, float, float] | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        where = "scan spec"
        scanner = self.scanner
        if isinstance(scanner, str):
            if scanner not in SCANNERS:
                raise ToolInputError(where, f"unknown scanner '{scanner}' (presets: {', '.join(SCANNERS)})")
            object.__setattr__(self, "scanner", SCANNERS[scanner])
        elif not isinstance(scanner, ScannerModel):
            raise ToolInputError(where, f"scanner must be a ScannerModel or a preset name, got {type(scanner)}")
        scanner = self.scanner
        if not (isinstance(self.n_views, (int, np.integer)) and 1 <= self.n_views <= 4):
            raise ToolInputError(where, f"n_views must be 1-4, got {self.n_views}")
        if not scanner.min_range_m <= self.distance_m <= scanner.max_range_m:
            raise ToolInputError(where, f"distance_m {self.distance_m} lies outside the {scanner.name} camera's "
                                        f"range {scanner.min_range_m}-{scanner.max_range_m} m")
        if not 0 < self.elevation_deg <= 90:
            raise ToolInputError(where, f"elevation_deg must lie in (0, 90] (above the table), "
                                        f"got {self.elevation_deg}")
        if self.azimuth_deg is not None and not np.isfinite(self.azimuth_deg):
            raise ToolInputError(where, f"azimuth_deg must be finite or None, got {self.azimuth_deg}")
        if self.n_points is not None and not (isinstance(self.n_points, (int, np.integer))
                                              and 100 <= self.n_points <= 500_000):
            raise ToolInputError(where, f"n_points must be None or 100-500000, got {self.n_points}")
        if not 0 <= self.hole_share < 0.5:
            raise ToolInputError(where, f"hole_share must lie in [0, 0.5), got {self.hole_share}")
        if not (isinstance(self.n_holes, (int, np.integer)) and 0 <= self.n_holes <= 100):
            raise ToolInputError(where, f"n_holes must be 0-100, got {self.n_holes}")
        if not 0 <= self.thin_loss <= 1:
            raise ToolInputError(where, f"thin_loss must lie in [0, 1], got {self.thin_loss}")
        if not (isinstance(self.seed, (int, np.integer)) and self.seed >= 0):
            raise ToolInputError(where, f"seed must be a non-negative integer, got {self.seed}")
        if self.up is not None:
            up = np.asarray(self.up, dtype=np.float64)
            if up.shape != (3,) or not np.isfinite(up).all() or np.linalg.norm(up) < 1e-9:
                raise ToolInputError(where, f"up must be a non-zero 3-vector or None, got {self.up}")
            object.__setattr__(self, "up", tuple(float(v) for v in up / np.linalg.norm(up)))

    def replace(self, **changes) -> "ScanSpec":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)
