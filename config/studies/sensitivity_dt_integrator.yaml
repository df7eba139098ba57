# Sensitivity to the time step and the integrator: the same gait at dt = 5, 10, 20 ms, Euler and RK4,
# 1 and 4 plant substeps per tick (12 trials of 2 gait cycles). The OPC's prediction ranges stay as
# configured (opc.dt_ss, opc.dt_ds).
name: sensitivity-dt-integrator
parameters:
  simulation.dt: {values: [0.005, 0.01, 0.02]}
  simulation.integrator: {values: [euler, rk4]}
  simulation.substeps: {values: [1, 4]}
sampling: grid
seed: 1
run: {cycles: 2}
