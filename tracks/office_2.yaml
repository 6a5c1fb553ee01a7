description: "West from the east end, through a north-east room and its inner door, out into the cross hallway's north end."
scene: office
train: false
eval: false
start:
  position: [14.2, 0, 1.5]
  yaw_deg: 180
waypoints:
  - position: [8, 0, 1.5]
    direction: [-0.99, 0.12, -0.04]
    tolerance: 0.6
  - position: [5.01, 1.08, 1.1]
    direction: [0, 1, 0]
    tolerance: 0.3
  - position: [3.7, 5.85, 1.1]
    direction: [-1, 0, 0]
    tolerance: 0.3
  - position: [-0.24, 1.08, 1.1]
    direction: [0, -1, 0]
    tolerance: 0.3
  - position: [-3.56, 0, 1.5]
    direction: [-0.46, 0.89, 0.06]
    tolerance: 0.6
  - position: [-3.56, 7.5, 1.5]
    direction: [0, 1, 0]
    tolerance: 0.6
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [14.2, 0, 1.5]
  - [8.595, -0.072, 1.524]
  - [8, 0, 1.5]
  - [7.405, 0.072, 1.476]
  - [5.01, 0.48, 1.1]
  - [5.01, 1.08, 1.1]
  - [5.01, 1.68, 1.1]
  - [4.3, 5.85, 1.1]
  - [3.7, 5.85, 1.1]
  - [3.1, 5.85, 1.1]
  - [-0.24, 1.68, 1.1]
  - [-0.24, 1.08, 1.1]
  - [-0.24, 0.48, 1.1]
  - [-3.285, -0.532, 1.464]
  - [-3.56, 0, 1.5]
  - [-3.835, 0.532, 1.536]
  - [-3.56, 6.9, 1.5]
  - [-3.56, 7.5, 1.5]
  - [-3.56, 8.1, 1.5]
