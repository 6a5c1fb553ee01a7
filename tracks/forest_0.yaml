description: "West to east across the whole forest at constant height."
scene: forest
train: false
eval: false
start:
  position: [-27.9, -0.1, 1.5]
  yaw_deg: 9.24611
waypoints:
  - position: [-15, 2, 1.5]
    direction: [1, -0.08, 0]
    tolerance: 1
  - position: [0.8, -2.4, 1.5]
    direction: [1, -0.02, 0]
    tolerance: 1
  - position: [15, 1.5, 1.5]
    direction: [0.99, 0.1, 0]
    tolerance: 1
  - position: [26.9, 0.1, 1.5]
    direction: [0.99, -0.12, 0]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-27.9, -0.1, 1.5]
  - [-16.4, 2.8, 1.4]
  - [-15.598, 2.048, 1.5]
  - [-15, 2, 1.5]
  - [-14.402, 1.952, 1.5]
  - [-8.4, -1.6, 1.4]
  - [-0.2, -3, 1.4]
  - [0.2, -2.388, 1.5]
  - [0.8, -2.4, 1.5]
  - [1.4, -2.412, 1.5]
  - [13.6, 0.8, 1.4]
  - [14.403, 1.44, 1.5]
  - [15, 1.5, 1.5]
  - [15.597, 1.56, 1.5]
  - [26.304, 0.172, 1.5]
  - [26.9, 0.1, 1.5]
  - [27.496, 0.028, 1.5]
