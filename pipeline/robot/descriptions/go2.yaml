# Robot description of the Unitree Go2. Used with the built-in model ("builtin:go2") and, unchanged,
# with MuJoCo Menagerie's go2.xml / scene.xml (same body and joint names).
name: go2
model: builtin:go2
anchor_body: base
joints: [FL_hip_joint, FL_thigh_joint, FL_calf_joint,
         FR_hip_joint, FR_thigh_joint, FR_calf_joint,
         RL_hip_joint, RL_thigh_joint, RL_calf_joint,
         RR_hip_joint, RR_thigh_joint, RR_calf_joint]
default_pose:
  # Where the simulated Go2 stands: its foot spheres (r 0.022) are soft contacts (solimp width 2.2 cm) that
  # sink 1.3 cm into the floor under its weight. A reference standing higher is one no policy can match.
  root_height: 0.275
  joints: [0.0, 0.9, -1.8, 0.0, 0.9, -1.8, 0.0, 0.9, -1.8, 0.0, 0.9, -1.8]
feet:
  - {name: FL_foot, body: FL_calf, offset: [-0.002, 0.0, -0.213]}
  - {name: FR_foot, body: FR_calf, offset: [-0.002, 0.0, -0.213]}
  - {name: RL_foot, body: RL_calf, offset: [-0.002, 0.0, -0.213]}
  - {name: RR_foot, body: RR_calf, offset: [-0.002, 0.0, -0.213]}
foot_radius: 0.022
tracking:
  # PD position control about the default pose: q* = default + action_scale · a.
  kp: [40.0, 40.0, 40.0]   # per (hip, thigh, calf), repeated for every leg
  kd: [1.0, 1.0, 1.0]
  action_scale: 0.25
# Measured with bench/terminations.py (plain MuJoCo, the motors' torque-speed envelope); figures in bench/README.md.
motors:
  joint_velocity: [30.1, 30.1, 15.7]   # rad/s per (hip, thigh, calf): the velocity limits of Unitree's Go2 URDF
  max_jump_height_m: 0.4               # a full-torque push from a crouch lifts the root 25 cm; room for technique
terminations:
  anchor_height_m: 0.09                # half the 18.2 cm a collapsed Go2 (motors off) drops
  gravity: 0.18                        # 1 - cos 35°: the PD about the default pose comes back from 30° of roll, not 35°
  end_effector_height_m: 0.2           # feet and calves this far from their reference heights: half a leg
  anchor_position_m: 0.5               # the root half a metre from the reference's: lost (the Go2 is 0.7 m long)
landmarks:
  - {name: FL_foot, body: FL_calf, offset: [-0.002, 0.0, -0.213]}
  - {name: FR_foot, body: FR_calf, offset: [-0.002, 0.0, -0.213]}
  - {name: RL_foot, body: RL_calf, offset: [-0.002, 0.0, -0.213]}
  - {name: RR_foot, body: RR_calf, offset: [-0.002, 0.0, -0.213]}
  - {name: FL_knee, body: FL_calf, offset: [0.0, 0.0, 0.0]}
  - {name: FR_knee, body: FR_calf, offset: [0.0, 0.0, 0.0]}
  - {name: RL_knee, body: RL_calf, offset: [0.0, 0.0, 0.0]}
  - {name: RR_knee, body: RR_calf, offset: [0.0, 0.0, 0.0]}
  - {name: FL_hip, body: FL_thigh, offset: [0.0, 0.0, 0.0]}
  - {name: FR_hip, body: FR_thigh, offset: [0.0, 0.0, 0.0]}
  - {name: RL_hip, body: RL_thigh, offset: [0.0, 0.0, 0.0]}
  - {name: RR_hip, body: RR_thigh, offset: [0.0, 0.0, 0.0]}
  - {name: FL_abduction, body: FL_hip, offset: [0.0, 0.0, 0.0]}
  - {name: FR_abduction, body: FR_hip, offset: [0.0, 0.0, 0.0]}
  - {name: RL_abduction, body: RL_hip, offset: [0.0, 0.0, 0.0]}
  - {name: RR_abduction, body: RR_hip, offset: [0.0, 0.0, 0.0]}
  - {name: base_front, body: base, offset: [0.19, 0.0, 0.012]}
  - {name: base_back, body: base, offset: [-0.19, 0.0, 0.012]}
  - {name: base_center, body: base, offset: [0.0, 0.0, 0.057]}
  - {name: head, body: base, offset: [0.31, 0.0, 0.012]}
camera:
  # The canonical fixed camera: looks at the standing robot from the front-left, slightly above.
  lookat: [0.0, 0.0, 0.2]
  distance: 1.35
  azimuth: -140.0    # degrees, MuJoCo free-camera convention (view direction; -140 sees the front-left)
  elevation: -18.0   # degrees; negative looks down
  fovy: 45.0
  width: 832
  height: 480
