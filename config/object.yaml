# The carried object and how each arm holds it — one description for both sides:
# the simulation builds the real object from it (dual_arm_sim, via sim.yaml's `object:`), the
# load-sharing node its model of the object (parameter `object_description`), the capacity maps theirs.
# Parsed by capacity_core.load_object_description. Units: kg, m, rad, N, Nm.
#
# Object frame: origin at the centre of mass, axes along the box edges.
# grasps.<arm>.position / rpy: the arm's TCP pose (panda_hand_tcp) in the object frame = the centre of the
# handle (or adapter) that hand holds. TCP frame: z the approach axis, y the fingers' closing axis.
name: box_12kg
mass: 12.0                     # kg; the simulation's true mass (`--true-mass` overrides it there only)
size: [0.20, 0.40, 0.09]       # m, full box edges (x, y, z); the handles stand on the top face near the y ends

# How the hands hold it (capacity_core.GraspSpec; its wrench set is capacity_core.grasp_wrench_set). Every law
# (lambda, optimal), the maps and the simulation's verdict use the same set.
grasp:
  # fixture: a stock Franka Hand cannot hold this box at the paper's splits (README, "Hands that hold"):
  # the paper does not say how its box was held; a lab carrying 12 kg bolts it to the flanges.
  type: fixture
  fixture:
    # Assumption (no published rating): an aluminium adapter plate on the ISO 9409-1 flange, rated per TCP axis
    # above what the arm's joints can apply at the grasp (about 100-200 N, 12-20 Nm through the 12 Nm wrist).
    force_max: [200.0, 200.0, 200.0]     # N
    moment_max: [15.0, 15.0, 15.0]       # Nm
    # fraction of the set the laws keep free for the arm controllers' feedback at the hand (their
    # feedback_wrench_max: auto is this much of the set: 20 N, 1.5 Nm per axis here)
    margin: 0.1
  parallel_gripper:
    grip_force: 70.0           # N per pad: the Franka Hand's continuous grasping force (datasheet)
    grip_force_max: 140.0      # N: the Franka Hand's maximum grasping force (datasheet)
    friction: 0.5              # assumption: plastic fingertip on aluminium, 0.3-0.5 (upper end)
    torsional_friction: 0.0033 # m, assumption: (2/3) mu r of a 1 cm-radius contact patch
    pad_size: [0.02, 0.02]     # m along TCP x, z: assumption, about a Franka fingertip's flat pad
    handle_width: 0.03         # m along TCP y: what the fingers close on (stroke 0-0.08 m)
    handle_length: 0.04        # m along TCP x
    handle_height: 0.03        # m along TCP z: the handle stands on the top face (z = 0.045), the TCP at its centre
    # fraction of the set kept free for the controllers' feedback (as the fixture's): a friction grasp's set is small
    # beside what the levelling needs. Measured, 140 N, 12 kg: 0.1 leaves the feedback 6 N / 0.06 Nm of torsion and
    # the box tilts 22 deg and slips; 0.3 (19 / 37 / 19 N, 0.65 / 0.19 / 0.65 Nm) carries it level (README, "Grasps")
    margin: 0.3

grasps:
  left_arm:
    position: [0.0, 0.15, 0.06]            # 0.15 m left of the centre of mass, 1.5 cm above the top face
    rpy: [3.141592653589793, 0.0, 0.0]     # top-down: TCP z pointing down
  right_arm:
    position: [0.0, -0.15, 0.06]
    rpy: [3.141592653589793, 0.0, 0.0]
