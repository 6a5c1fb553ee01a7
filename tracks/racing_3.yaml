description: "Ground-floor gates north and west, climb through the west opening, upper gates in the north-west and north-east."
scene: racing
train: false
eval: false
start:
  position: [11, -2, 1.5]
  yaw_deg: 110
waypoints:
  - position: [6.3, 1.13, 1.6]
    direction: [0.15, 0.99, 0]
    tolerance: 0.5
  - position: [-12.08, 5.05, 1.6]
    direction: [-0.98, 0.22, 0]
    tolerance: 0.5
  - position: [-5.43, -2.57, 4.15]
    direction: [0, 0, 1]
    tolerance: 1
  - position: [-12.33, 4.96, 5.9]
    direction: [0.94, -0.33, 0]
    tolerance: 0.5
  - position: [10.75, 4.31, 5.9]
    direction: [0.99, -0.11, 0]
    tolerance: 0.5
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [11, -2, 1.5]
  - [6.21, 0.537, 1.6]
  - [6.3, 1.13, 1.6]
  - [6.39, 1.723, 1.6]
  - [2.6, 4.8, 1.6]
  - [-11.495, 4.919, 1.6]
  - [-12.08, 5.05, 1.6]
  - [-12.665, 5.181, 1.6]
  - [-11, 3.8, 1.8]
  - [-5.43, -2.57, 3.55]
  - [-5.43, -2.57, 4.15]
  - [-5.43, -2.57, 4.75]
  - [-12.896, 5.159, 5.9]
  - [-12.33, 4.96, 5.9]
  - [-11.764, 4.761, 5.9]
  - [10.154, 4.376, 5.9]
  - [10.75, 4.31, 5.9]
  - [11.346, 4.244, 5.9]
