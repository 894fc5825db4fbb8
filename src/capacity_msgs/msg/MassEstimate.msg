# The carried object's mass and centre of mass, estimated from the arms' joint torque sensors while the pair
# holds it still (load_sharing_node, object_mass: estimate); published once (transient local), when it is complete.
# A force the pair cannot see (a person holding the object too) is in it: the pair weighs what it carries.
std_msgs/Header header             # stamp: the last capacity tick used; frame_id: "object" (the object description's frame)
float64 mass                       # kg: |sum of the hands' measured forces| / gravity
float64 mass_std                   # kg, one standard deviation: the torque sensors' uncertainty through each arm's Jacobian, and the scatter of the samples
geometry_msgs/Vector3 com_offset   # m, object frame: the centre of mass relative to the described one, its component across the weight (along the weight it is unobservable); zero without an object description
float64 com_offset_std             # m, one standard deviation of |com_offset| (first order)
uint32 samples                     # capacity ticks averaged
float64 duration                   # s, from the first to the last tick used
