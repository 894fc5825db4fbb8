# Safety reflex of a torque-controlled arm (Franka-style): a commanded joint torque exceeded its limit,
# the arm stopped and its brakes hold the joints.
std_msgs/Header header            # stamp: time of the event; frame_id: arm base frame
string arm
string joint                      # joint whose commanded torque exceeded its limit
float64 demanded                  # Nm, the commanded torque
float64 limit                     # Nm, the joint's torque limit (signed like demanded)
