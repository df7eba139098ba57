"""The contract monitor: does the loop realise what the law commanded?

Each tick, for a law of the acceleration interface (control/api.py):
    residual       = max_k |qdd_k - u_k| over the chain's joints [rad/s^2], qdd the plant's realised
                     accelerations, u the command;
    loop_violation = max_i |(Phi u + gamma)_i| in double support [rad/s^2, m/s^2] (0 in single support),
                     the command's violation of the acceleration-level loop closure.
Above `simulation.contract_tolerance` (0: never) either one fails the run naming the law, the tick
and both figures (errors.ContractViolation). An effort-level law commands torques: both are NaN
(nothing to compare). The in-process runner (sim.py) and the plant node use this one definition.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ContractViolation
from ..model.phases import PHASES
from .api import EFFORT
from .opc import loop_acceleration_terms


def loop_violation(kin, u) -> float:
    """max |Phi u + gamma| of the command u (12,) at the kinematics `kin` of the tick (0 without a loop)."""
    if not kin.chain.closed:
        return 0.0
    Phi, rhs = loop_acceleration_terms(kin)
    return float(np.max(np.abs(Phi @ np.asarray(u, float)[kin.chain.active] - rhs)))


def accel_residual(chain, u, qdd) -> float:
    """max |qdd - u| over the chain's joints."""
    act = chain.active
    return float(np.max(np.abs(np.asarray(qdd, float)[act] - np.asarray(u, float)[act])))


class ContractMonitor:
    def __init__(self, tolerance: float, law: str, interface: str):
        self.tolerance = float(tolerance)
        self.law = law
        self.interface = interface

    def measure(self, kin, u, qdd) -> tuple[float, float]:
        """(residual, loop_violation) of tick k; kin the kinematics of its state (before the step)."""
        if self.interface == EFFORT or u is None or not np.isfinite(u).all():
            return math.nan, math.nan
        return accel_residual(kin.chain, u, qdd), loop_violation(kin, u)

    def check(self, tick: int, phase: int, residual: float, loop: float) -> None:
        """ContractViolation if either figure is above the tolerance (and the tolerance is not 0)."""
        if self.tolerance > 0.0 and (residual > self.tolerance or loop > self.tolerance):
            raise ContractViolation(self.law, int(tick), PHASES[int(phase)], residual, loop, self.tolerance)
