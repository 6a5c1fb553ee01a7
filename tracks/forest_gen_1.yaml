description: "Generalization set, training track: south-east corner."
scene: forest
train: true
eval: false
start:
  position: [2, -18, 1.5]
  yaw_deg: 33.6901
waypoints:
  - position: [8, -14, 1.5]
    direction: [1, 0.08, 0.04]
    tolerance: 1
  - position: [14, -17, 2]
    direction: [1, 0.09, 0]
    tolerance: 1
  - position: [19.5, -13, 1.5]
    direction: [1, 0.08, -0.04]
    tolerance: 1
  - position: [27, -16, 1.5]
    direction: [0.93, -0.37, 0]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [2, -18, 1.5]
  - [6.2, -15.8, 1.4]
  - [7.402, -14.048, 1.476]
  - [8, -14, 1.5]
  - [8.598, -13.952, 1.524]
  - [13.402, -17.054, 2]
  - [14, -17, 2]
  - [14.598, -16.946, 2]
  - [19.2, -13.8, 1.6]
  - [18.902, -13.048, 1.524]
  - [19.5, -13, 1.5]
  - [20.098, -12.952, 1.476]
  - [20, -13.8, 1.4]
  - [26.443, -15.778, 1.5]
  - [27, -16, 1.5]
  - [27.557, -16.222, 1.5]
