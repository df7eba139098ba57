"""A control law for the fault tests: the OPC, until its system turns singular at a given call."""
from humanoid_gait.control.opc import OptimalPredictiveController
from humanoid_gait.errors import NumericalFailure


class SingularAfter30(OptimalPredictiveController):
    name = "singular_after_30"
    FAIL_AT = 30          # the 0-based call (= tick) that fails

    def configure(self, context):
        super().configure(context)
        self.calls = 0

    def update(self, tick, t, dt, phase, state, reference):
        self.calls += 1
        if self.calls > self.FAIL_AT:
            raise NumericalFailure("the OPC system is singular (rank 11 < 12)")
        return super().update(tick, t, dt, phase, state, reference)
