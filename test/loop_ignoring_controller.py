"""A control law for the contract tests: the OPC, but in double support its command breaks the loop
closure (one joint of the pivoting leg gets 1 rad/s^2 more than the closure allows)."""
from humanoid_gait.control.opc import OptimalPredictiveController


class LoopIgnoring(OptimalPredictiveController):
    name = "loop_ignoring"

    def update(self, tick, t, dt, phase, state, reference):
        u = super().update(tick, t, dt, phase, state, reference)
        if self.context.double_support:
            u[self.context.active[-1]] += 1.0
        return u
