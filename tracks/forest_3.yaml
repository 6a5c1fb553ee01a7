description: "Out-and-back loop in the north: east along y = 12, back along y = 6."
scene: forest
train: false
eval: false
start:
  position: [-20, 14, 1.5]
  yaw_deg: 0
waypoints:
  - position: [-8, 14, 1.5]
    direction: [1, -0.08, 0.02]
    tolerance: 1
  - position: [6, 12, 2]
    direction: [0.98, -0.19, 0.02]
    tolerance: 1
  - position: [18, 9, 2]
    direction: [0.03, -1, -0.08]
    tolerance: 1
  - position: [6.2, 5.8, 1.5]
    direction: [-0.99, -0.16, -0.02]
    tolerance: 1
  - position: [-7.9, 4.9, 1.5]
    direction: [-1, -0.06, 0]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-20, 14, 1.5]
  - [-16.2, 13.2, 1.4]
  - [-8.598, 14.048, 1.488]
  - [-8, 14, 1.5]
  - [-7.402, 13.952, 1.512]
  - [-3.8, 12.2, 2]
  - [5.411, 12.114, 1.988]
  - [6, 12, 2]
  - [6.589, 11.886, 2.012]
  - [17.982, 9.598, 2.048]
  - [18, 9, 2]
  - [18.018, 8.402, 1.952]
  - [14.8, 7.8, 1.6]
  - [7.4, 5.6, 1.6]
  - [6.792, 5.896, 1.512]
  - [6.2, 5.8, 1.5]
  - [5.608, 5.704, 1.488]
  - [-7.301, 4.936, 1.5]
  - [-7.9, 4.9, 1.5]
  - [-8.499, 4.864, 1.5]
