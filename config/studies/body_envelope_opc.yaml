# Body-size envelope of the opc control law: over which masses and heights does the walker stay
# sustainable (every wanted gait cycle walked) and its feet's contacts feasible? The gait scales with
# the height (gait.scale_with_height); the inertias with m h^2. 7 x 7 trials of 4 gait cycles.
#   humanoid-gait sweep config/studies/body_envelope_opc.yaml && humanoid-gait study-report body-envelope-opc-results
name: body-envelope-opc
base:
  overrides: {simulation.controller: opc}
parameters:
  walker.mass: {low: 40, high: 100, num: 7}       # kg
  walker.height: {low: 1.40, high: 2.00, num: 7}  # m
sampling: grid
seed: 1
run: {cycles: 4}
