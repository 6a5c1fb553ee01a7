description: "Main hallway from the west end to the east end, past the cross hallway."
scene: office
train: false
eval: false
start:
  position: [-14.2, 0, 1.5]
  yaw_deg: 0
waypoints:
  - position: [-9, 0, 1.5]
    direction: [1, 0, 0]
    tolerance: 0.6
  - position: [-3.56, 0, 1.5]
    direction: [1, 0, 0]
    tolerance: 0.6
  - position: [4, 0, 1.5]
    direction: [1, 0, 0]
    tolerance: 0.6
  - position: [13.5, 0, 1.5]
    direction: [1, 0, 0]
    tolerance: 0.6
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-14.2, 0, 1.5]
  - [-9.6, 0, 1.5]
  - [-9, 0, 1.5]
  - [-8.4, 0, 1.5]
  - [-4.16, 0, 1.5]
  - [-3.56, 0, 1.5]
  - [-2.96, 0, 1.5]
  - [3.4, 0, 1.5]
  - [4, 0, 1.5]
  - [4.6, 0, 1.5]
  - [12.9, 0, 1.5]
  - [13.5, 0, 1.5]
  - [14.1, 0, 1.5]
