"""The humanoid_gait benchmark: how fast the core and the ROS graph run, beside their targets.

Ships with the source tree, not with the installed package. From a checkout:

    python -m benchmarks [--quick] [--output bench.json] [--sections core,pinocchio,ros,realtime]
    python benchmarks/run_bench.py ...         humanoid-gait bench ...

Sections (all figures SI; the table prints each one beside its target with PASS/MISS):
  core       wall time of every tick of the in-process runner (selector, reference, OPC, computed
             torque, plant with all reactions), timed with perf_counter around `sim.tick_once` +
             `plant.step`, grouped by phase type (SS, DS); real-time factor; per-stage split
             (benchmarks.core).
  pinocchio  on the states of that same run: the plant's direct dynamics with every reaction against
             Pinocchio doing the same work on the same model built from the body parameters
             (benchmarks.pinocchio_compare).
  ros        lockstep ticks/s of the node graph (bringup, one process per node, recorder on) and
             `--composed`, beside an EMPTY pipeline of the same nodes, topics, message types, QoS
             and lockstep hops with no computation (the middleware floor, benchmarks.empty_pipeline),
             processes and composed, in two kinds: its stages publish and read serialized CDR as ours
             do (the strict floor), or rclpy message objects (the usual rclpy pipeline).
  realtime   the graph paced at 100 Hz (bringup --real-time), processes and composed: missed
             deadlines, tick jitter |interval between tick starts - tick period| and the lag behind
             the tick grid, both from the arrival of /clock at a probe in its own process
             (benchmarks.clock); and the delivery floor, one paced /clock publisher and the probe.
  footprint  (from the ros and realtime runs) peak RSS per node (VmHWM from /proc, polled while the
             processes live), bag bytes per simulated second, start-up time to the first tick.

Every ROS process gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS domain of its own run.
Children are ended by PID after a deadline (benchmarks.processes).
"""
