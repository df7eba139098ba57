"""A control law for the fault tests: the OPC, until its system turns singular at a given call."""
from humanoid_gait.control.opc import OptimalPredictiveController
from humanoid_gait.errors import NumericalFailure


class SingularAfter30(OptimalPredictiveController):
    name = "singular_after_30"
    config_section = "opc"
    FAIL_AT = 30          # the 0-based call (= tick) that fails

    def __init__(self, model, opc, rtol=1e-9):
        super().__init__(model, opc, rtol)
        self.calls = 0

    def command(self, phase, q, qd, ref, points):
        self.calls += 1
        if self.calls > self.FAIL_AT:
            raise NumericalFailure("the OPC system is singular (rank 11 < 12)")
        return super().command(phase, q, qd, ref, points)
