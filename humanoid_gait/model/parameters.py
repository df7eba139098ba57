"""Body parameters of the walker, all derived from total mass m and height h (Tables 2.4-2.7)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WalkerParameters:
    """Masses [kg], lengths [m] and principal inertias about mass centres [kg m^2].

    Symbols: m1 (HAT), m4/m5 thigh, m6/m7 shank, m10/m11 foot; a1 hip width, a4 thigh,
    a6 shank, a10 ankle height, d10 heel-to-toe-joint, c1 HAT mass-centre height above O1.
    Thigh and shank mass centres sit at half their length (c4 = a4/2, c6 = a6/2); the foot
    mass centre is at heel + d10/3 x + a10/3 z (eq. 3.1).
    """

    mass: float
    height: float
    gravity: float
    m_hat: float
    m_thigh: float
    m_shank: float
    m_foot: float
    a1: float
    a_thigh: float
    a_shank: float
    a_ankle: float
    d_foot: float
    c_hat: float
    inertia_hat: np.ndarray
    inertia_thigh: np.ndarray
    inertia_shank: np.ndarray
    inertia_foot: np.ndarray

    @property
    def a1_half(self) -> float:
        """a1l = a1r = a1/2."""
        return 0.5 * self.a1

    @property
    def c_thigh(self) -> float:
        return 0.5 * self.a_thigh

    @property
    def c_shank(self) -> float:
        return 0.5 * self.a_shank

    @property
    def total_mass(self) -> float:
        """Sum of the segment masses (equals `mass` with the thesis's fractions)."""
        return self.m_hat + 2 * (self.m_thigh + self.m_shank + self.m_foot)

    @property
    def weight(self) -> float:
        return self.total_mass * self.gravity

    @classmethod
    def from_config(cls, walker: dict) -> "WalkerParameters":
        m = float(walker["mass"])
        h = float(walker["height"])
        mf = walker["mass_fraction"]
        lf = walker["length_fraction"]
        ref = walker["inertia_reference"]
        scale = (m * h * h) / (float(ref["mass"]) * float(ref["height"]) ** 2)
        inertia = {k: scale * np.asarray(v, dtype=float) for k, v in walker["inertia"].items()}
        a1 = lf["hip_width"] * h
        return cls(
            mass=m, height=h, gravity=float(walker["gravity"]),
            m_hat=mf["hat"] * m, m_thigh=mf["thigh"] * m, m_shank=mf["shank"] * m,
            m_foot=mf["foot"] * m,
            a1=a1, a_thigh=lf["thigh"] * h, a_shank=lf["shank"] * h,
            a_ankle=lf["ankle_height"] * h, d_foot=lf["foot_length"] * h,
            c_hat=walker["hat_com_fraction"] * a1,
            inertia_hat=inertia["hat"], inertia_thigh=inertia["thigh"],
            inertia_shank=inertia["shank"], inertia_foot=inertia["foot"],
        )
