description: "North along the cross hallway, east along the main hallway, through two south-east rooms and back out."
scene: office
train: false
eval: false
start:
  position: [-3.56, -8.2, 1.5]
  yaw_deg: 90
waypoints:
  - position: [-3.56, -4, 1.5]
    direction: [0, 1, 0]
    tolerance: 0.6
  - position: [-3.56, 0, 1.5]
    direction: [0.94, 0.34, -0.05]
    tolerance: 0.6
  - position: [4.49, -1.08, 1.1]
    direction: [0, -1, 0]
    tolerance: 0.3
  - position: [6.69, -5.68, 1.1]
    direction: [1, 0, 0]
    tolerance: 0.3
  - position: [7.95, -1.08, 1.1]
    direction: [0, 1, 0]
    tolerance: 0.3
  - position: [12, 0, 1.5]
    direction: [0.96, 0.26, 0.1]
    tolerance: 0.6
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-3.56, -8.2, 1.5]
  - [-3.56, -4.6, 1.5]
  - [-3.56, -4, 1.5]
  - [-3.56, -3.4, 1.5]
  - [-4.124, -0.204, 1.53]
  - [-3.56, 0, 1.5]
  - [-2.996, 0.204, 1.47]
  - [4.49, -0.48, 1.1]
  - [4.49, -1.08, 1.1]
  - [4.49, -1.68, 1.1]
  - [6.09, -5.68, 1.1]
  - [6.69, -5.68, 1.1]
  - [7.29, -5.68, 1.1]
  - [7.95, -1.68, 1.1]
  - [7.95, -1.08, 1.1]
  - [7.95, -0.48, 1.1]
  - [11.424, -0.156, 1.44]
  - [12, 0, 1.5]
  - [12.576, 0.156, 1.56]
