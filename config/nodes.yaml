# Parameters of the humanoid_gait nodes (ROS 2 parameter-file format). The core's own parameters
# are in walker.yaml. Override any of them on the command line: `key:=value` or `--ros-args -p key:=value`.
/**:
  ros__parameters:
    use_sim_time: true       # every node but the plant (the clock source) follows /clock
    tick_timeout: 5.0        # wall s a node waits for an input of its tick before it reports a stall
plant:
  ros__parameters:
    use_sim_time: false      # the plant publishes /clock
    real_time: false         # true: pace ticks to the wall clock and count deadline misses
    cycles: 2                # gait cycles to run (0 = no limit)
    seconds: 0.0             # sim seconds to run (0 = no limit)
    max_ticks: 0             # ticks to run (0 = no limit)
    status_every: 100        # ticks between /humanoid_gait/status messages
recorder:
  ros__parameters:
    drain_timeout: 10.0      # wall s to wait at the end for messages still in flight
    nice: 10                 # niceness of its process: the loop's stages go first (0..19; not composed)
visualizer:
  ros__parameters:
    nice: 10                 # as the recorder: it only observes
