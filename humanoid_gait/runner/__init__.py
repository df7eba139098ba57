"""The in-process runner's parts, ROS-free (humanoid_gait.sim runs the loop with them):

    stages.py    builds the five stages of the loop from the config
    signals.py   the per-tick signal layout a run records (Record, the 9-entry reference layout)
    run_rule.py  when a run ends (cycles, duration, tick limit, stall): shared with the plant node
    metrics.py   the summary metrics of a run (tracking RMS, distance, speed, peak torques), the one
                 definition sim, analyze and bringup's summary report
"""
