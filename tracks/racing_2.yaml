description: "Vertical figure: up through the west opening, across, down through the east opening, and up again through the west."
scene: racing
train: false
eval: false
start:
  position: [-9, -1, 1.5]
  yaw_deg: -20
waypoints:
  - position: [-5.43, -2.57, 4.15]
    direction: [0, 0, 1]
    tolerance: 1
  - position: [1, -4, 6]
    direction: [0.98, -0.2, 0]
    tolerance: 1
  - position: [7.15, -5.21, 4.15]
    direction: [0, 0, -1]
    tolerance: 1
  - position: [0, -7, 1.5]
    direction: [-0.98, 0.2, 0]
    tolerance: 1
  - position: [-5.43, -2.57, 4.15]
    direction: [0, 0, 1]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-9, -1, 1.5]
  - [-5.43, -2.57, 3.55]
  - [-5.43, -2.57, 4.15]
  - [-5.43, -2.57, 4.75]
  - [0.412, -3.88, 6]
  - [1, -4, 6]
  - [1.588, -4.12, 6]
  - [7.15, -5.21, 4.75]
  - [7.15, -5.21, 4.15]
  - [7.15, -5.21, 3.55]
  - [0.588, -7.12, 1.5]
  - [0, -7, 1.5]
  - [-0.588, -6.88, 1.5]
  - [-5.43, -2.57, 3.55]
  - [-5.43, -2.57, 4.15]
  - [-5.43, -2.57, 4.75]
