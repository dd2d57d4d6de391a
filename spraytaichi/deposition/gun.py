"""Spray gun model: the deposition model of Duncan et al. as used in the thesis (Sec. 2.4).

The flow rate distribution at a surface point p from a gun at q spraying along the unit axis s is

    f(p, q) = cos(theta_imp) * Theta(theta) * zeta(theta_imp) / r^2          [1/mm^2]

with r = |p - q|, the spray angle theta between p - q and s (limited by the opening half-angle gamma),
and the impact angle theta_imp between q - p and the surface normal n(p). A spray time t deposits the
height f * V_T * t (Eq. 2.1).

Theta is a droplet distribution per solid angle, normalised here so that its integral over the cone's
solid angle is one: since cos(theta_imp) dA / r^2 is exactly the solid angle an area element subtends,
a gun spraying normally onto a large plane deposits the volume V_T * t * zeta (for constant zeta).
Profiles (`profile`):
- "uniform": Theta constant inside the cone;
- "gaussian": Theta ~ exp(-theta^2 / (2 sigma^2)), truncated at gamma (sigma = profile_width);
- "beta": Theta ~ (1 - tan^2(theta) / tan^2(gamma))^(beta - 1), the beta distribution footprint
  (Balkan & Arikan) whose plane footprint is (1 - rho^2 / R^2)^(beta - 1).
Sticking fraction zeta (`sticking`): "constant" (zeta0) or "cos_power" (zeta0 * cos(theta_imp)^k).
This module is plain numpy; the Taichi kernels evaluate the same formulas from `kernel_params()`,
with Theta tabulated over cos(theta).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import cached_property

import numpy as np
from scipy import integrate

PROFILES = {"uniform": 0, "gaussian": 1, "beta": 2}
STICKING = {"constant": 0, "cos_power": 1}


@dataclass(frozen=True)
class GunModel:
    """A spray gun. Angles in radians, flow in mm^3/s.

    opening_angle: half-angle gamma of the spray cone (0 < gamma < pi/2).
    flow: volume flow rate V_T.
    profile / profile_width / beta: the spray profile Theta (see the module docstring); profile_width
      is the Gaussian's sigma in radians (default gamma / 4, so the profile has fallen to exp(-8),
      3e-4 of its peak, at the cone edge: a wider Gaussian is cut off by a step there, and that step,
      summed over irregularly placed guns, leaves a coating noisy at the gun spacing), beta the beta
      profile's exponent (> 1).
    sticking / sticking_fraction / sticking_exponent: zeta = zeta0 (* cos^k of the impact angle).
    """

    opening_angle: float = math.radians(18.33)
    flow: float = 300.0
    profile: str = "gaussian"
    profile_width: float | None = None
    beta: float = 2.0
    sticking: str = "constant"
    sticking_fraction: float = 1.0
    sticking_exponent: float = 1.0

    def __post_init__(self):
        if not (0.0 < self.opening_angle < math.pi / 2):
            raise ValueError(f"opening angle must be in (0, 90) degrees, got {math.degrees(self.opening_angle):.6g}")
        if not (self.flow > 0.0 and math.isfinite(self.flow)):
            raise ValueError(f"flow must be a positive number of mm^3/s, got {self.flow!r}")
        if self.profile not in PROFILES:
            raise ValueError(f"profile must be one of {list(PROFILES)}, got {self.profile!r}")
        if self.sticking not in STICKING:
            raise ValueError(f"sticking must be one of {list(STICKING)}, got {self.sticking!r}")
        if self.profile_width is not None and not (self.profile_width > 0.0):
            raise ValueError(f"profile width must be > 0, got {self.profile_width!r}")
        if not (self.beta >= 1.0):
            raise ValueError(f"beta exponent must be >= 1, got {self.beta!r}")
        if not (0.0 < self.sticking_fraction <= 1.0):
            raise ValueError(f"sticking fraction must be in (0, 1], got {self.sticking_fraction!r}")
        if not (self.sticking_exponent >= 0.0):
            raise ValueError(f"sticking exponent must be >= 0, got {self.sticking_exponent!r}")

    @property
    def sigma(self) -> float:
        """Width of the Gaussian profile, radians."""
        return self.profile_width if self.profile_width is not None else self.opening_angle / 4.0

    def profile_shape(self, theta: np.ndarray) -> np.ndarray:
        """Un-normalised Theta(theta) for theta in [0, gamma]; zero outside the cone."""
        theta = np.asarray(theta, dtype=np.float64)
        inside = (theta >= 0.0) & (theta <= self.opening_angle)
        if self.profile == "uniform":
            shape = np.ones_like(theta)
        elif self.profile == "gaussian":
            shape = np.exp(-0.5 * (theta / self.sigma) ** 2)
        else:
            ratio = np.tan(np.clip(theta, 0.0, self.opening_angle)) / math.tan(self.opening_angle)
            shape = np.clip(1.0 - ratio**2, 0.0, None) ** (self.beta - 1.0)
        return np.where(inside, shape, 0.0)

    @cached_property
    def profile_norm(self) -> float:
        """Constant c with integral over the cone of c * shape(theta) dOmega = 1."""
        solid, _ = integrate.quad(lambda t: float(self.profile_shape(t)) * 2.0 * math.pi * math.sin(t),
                                  0.0, self.opening_angle, epsabs=0.0, epsrel=1e-12, limit=200)
        return 1.0 / solid

    def profile_density(self, theta: np.ndarray) -> np.ndarray:
        """Normalised Theta(theta), per steradian."""
        return self.profile_norm * self.profile_shape(theta)

    def sticking_factor(self, cos_impact: np.ndarray) -> np.ndarray:
        """zeta as a function of cos(theta_imp) (>= 0)."""
        cos_impact = np.clip(np.asarray(cos_impact, dtype=np.float64), 0.0, 1.0)
        if self.sticking == "constant":
            return np.full_like(cos_impact, self.sticking_fraction)
        return self.sticking_fraction * cos_impact**self.sticking_exponent

    def flux(self, gun_position: np.ndarray, spray_direction: np.ndarray, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Reference numpy evaluation of f(p, q) for broadcastable arrays (..., 3) -> (...,) [1/mm^2].

        Zero outside the cone and on surfaces facing away from the gun; visibility is not included.
        """
        ray = points - gun_position
        r2 = np.einsum("...i,...i->...", ray, ray)
        r = np.sqrt(r2)
        cos_theta = np.einsum("...i,...i->...", ray, spray_direction) / r
        cos_impact = -np.einsum("...i,...i->...", ray, normals) / r
        theta = np.arccos(np.clip(cos_theta, -1.0, 1.0))
        value = cos_impact * self.profile_density(theta) * self.sticking_factor(cos_impact) / r2
        return np.where((cos_impact > 0.0) & (cos_theta >= math.cos(self.opening_angle)), value, 0.0)

    def footprint_radius(self, distance: float) -> float:
        """Radius of the spray footprint on a plane normal to the axis at the given distance, mm."""
        return distance * math.tan(self.opening_angle)

    def profile_table(self, size: int = 8193) -> np.ndarray:
        """Normalised Theta sampled at equal steps of cos(theta) from cos(gamma) to 1, (size,) per sr."""
        cos_theta = np.linspace(math.cos(self.opening_angle), 1.0, size)
        return self.profile_density(np.minimum(np.arccos(np.clip(cos_theta, -1.0, 1.0)), self.opening_angle))

    @cached_property
    def _kernel_params(self) -> tuple[np.ndarray, int, np.ndarray]:
        floats = np.array([math.cos(self.opening_angle), self.opening_angle, math.tan(self.opening_angle),
                           self.profile_norm, self.sigma, self.beta, self.sticking_fraction, self.sticking_exponent])
        return floats, STICKING[self.sticking], self.profile_table()

    def kernel_params(self) -> tuple[np.ndarray, int, np.ndarray]:
        """Parameters for the Taichi kernels: (floats (8,), sticking id, profile table (T,)).

        floats: cos(gamma), gamma, tan(gamma), Theta norm, sigma, beta, zeta0, k; sticking id:
        constant 0, cos_power 1; the table samples Theta over cos(theta) (see `profile_table`).
        Computed once per gun model (the dataclass is frozen).
        """
        return self._kernel_params

    def describe(self) -> dict:
        """Plain-data echo for reports (angles in degrees)."""
        data = asdict(self)
        data["opening_angle_deg"] = math.degrees(data.pop("opening_angle"))
        width = data.pop("profile_width")
        data["profile_width_deg"] = math.degrees(self.sigma) if self.profile == "gaussian" else (
            math.degrees(width) if width is not None else None)
        data["profile_norm_per_sr"] = self.profile_norm
        return data
