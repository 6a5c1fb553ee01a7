description: "Slalom along the southern edge with altitude changes."
scene: forest
train: false
eval: false
start:
  position: [-25.8, -13.9, 1.5]
  yaw_deg: 26.5651
waypoints:
  - position: [-18, -10, 1]
    direction: [0.99, -0.13, 0.06]
    tolerance: 1
  - position: [-10, -16, 2.5]
    direction: [1, 0, 0]
    tolerance: 1
  - position: [-2, -10, 1]
    direction: [1, 0, 0.03]
    tolerance: 1
  - position: [6.1, -16, 3]
    direction: [1, 0, 0.03]
    tolerance: 1
  - position: [14, -10, 1.5]
    direction: [0.99, 0.11, -0.06]
    tolerance: 1
  - position: [24, -14, 2]
    direction: [0.93, -0.37, 0.05]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-25.8, -13.9, 1.5]
  - [-18.594, -9.922, 0.964]
  - [-18, -10, 1]
  - [-17.406, -10.078, 1.036]
  - [-11.8, -16, 2.4]
  - [-10.6, -16, 2.5]
  - [-10, -16, 2.5]
  - [-9.4, -16, 2.5]
  - [-2.6, -10, 0.982]
  - [-2, -10, 1]
  - [-1.4, -10, 1.018]
  - [4.8, -16.6, 2.6]
  - [5.5, -16, 2.982]
  - [6.1, -16, 3]
  - [6.7, -16, 3.018]
  - [9.4, -12, 2.4]
  - [13.405, -10.066, 1.536]
  - [14, -10, 1.5]
  - [14.595, -9.934, 1.464]
  - [22.2, -12.6, 2]
  - [23.443, -13.778, 1.97]
  - [24, -14, 2]
  - [24.557, -14.222, 2.03]
