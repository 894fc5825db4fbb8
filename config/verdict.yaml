# What the experiment counts as "carried" (capacity_bringup.analysis.Verdict; run_experiment --verdict FILE).
# A person watching the run: the object on the operator's target and level, no reflex, every torque within
# its limit, the grasp held (its slip bounds are the simulation's grasp_monitor, config/sim.yaml), and the
# arms - not the person - carrying the weight. Units: s, m, deg, fractions.
settle_time: 0.5                 # s after the first split: the arms take the load over from the start-up hold
max_position_error: 0.03         # m, object vs the operator's target, throughout after settle_time
max_orientation_error_deg: 3.0   # deg, object vs the target orientation, throughout after settle_time
drop_height: 0.05                # m below the target: the object has come down (onto the operator)
max_operator_weight_share: 0.05  # mean vertical operator force / true weight, after settle_time
max_operator_saturation: 0.01    # fraction of the time (after settle_time) the operator's force is at its cap
max_demand_error: 0.05           # |weight the split was made for - true weight| / true weight, after settle_time:
                                 # a split told the wrong mass publishes margins that are not the arms'
saturation_level: 0.99           # the operator's force counts as saturated at this fraction of its cap
