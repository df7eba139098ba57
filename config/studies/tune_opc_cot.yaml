# Tuning the OPC's weights for cost of transport: the thesis chose them "by trial and error". Each
# weight vector of the feasible gait's outputs (opc.*_zmp, see config/walker.yaml) is scaled by a
# factor (log-uniform), the walker must walk 10 gait cycles with a tracking RMS below 10 mm.
#   humanoid-gait tune config/studies/tune_opc_cot.yaml   ->  tune-opc-cot-tune/best.yaml
#   humanoid-gait bringup --walker-config tune-opc-cot-tune/best.yaml
name: tune-opc-cot
base:
  overrides: {simulation.controller: opc}
parameters:
  opc.h_ss_zmp: {low: 0.2, high: 5.0, log: true, scale: true}
  opc.r_ss_zmp: {low: 0.2, high: 5.0, log: true, scale: true}
  opc.h_ds_zmp: {low: 0.2, high: 5.0, log: true, scale: true}
  opc.r_ds_zmp: {low: 0.2, high: 5.0, log: true, scale: true}
sampling: lhs          # `sweep` of this file: 16 Latin-hypercube points of the same ranges
samples: 16
seed: 7
run: {cycles: 10}
tune:
  sampler: tpe
  trials: 40
  batch: 2
  objective: cost_of_transport
  direction: minimize
  constraints:
    - {metric: cycles, min: 10}
    - {metric: tracking_rms_m, max: 0.010}
  pruner: {startup_trials: 6, warmup_cycles: 2}
