# Body-size envelope of the resolved_acceleration control law: over which masses and heights does the walker stay
# sustainable (every wanted gait cycle walked) and its feet's contacts feasible? The gait scales with
# the height (gait.scale_with_height); the inertias with m h^2. 7 x 7 trials of 4 gait cycles.
#   humanoid-gait sweep config/studies/body_envelope_resolved_acceleration.yaml && humanoid-gait study-report body-envelope-resolved_acceleration-results
name: body-envelope-resolved_acceleration
base:
  overrides: {simulation.controller: resolved_acceleration}
parameters:
  walker.mass: {low: 40, high: 100, num: 7}       # kg
  walker.height: {low: 1.40, high: 2.00, num: 7}  # m
sampling: grid
seed: 1
run: {cycles: 4}
