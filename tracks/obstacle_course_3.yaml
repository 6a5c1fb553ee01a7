description: "East half with sharp turns: under, through the lane gaps, over, and a climb at the end."
scene: obstacle_course
train: false
eval: false
start:
  position: [0, -4.2, 1.5]
  yaw_deg: 90
waypoints:
  - position: [0, 1.02, 2.6]
    direction: [0, 1, 0]
    tolerance: 0.5
  - position: [1.6, 4.35, 1.5]
    direction: [1, 0, 0]
    tolerance: 0.4
  - position: [3.2, -0.03, 1]
    direction: [0, -1, 0]
    tolerance: 0.5
  - position: [4.8, -4.25, 1.5]
    direction: [1, 0, 0]
    tolerance: 0.4
  - position: [6.4, -1.38, 2.3]
    direction: [0, 1, 0]
    tolerance: 0.5
  - position: [6.4, 3.5, 3.2]
    direction: [0, 1, 0]
    tolerance: 0.6
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [0, -4.2, 1.5]
  - [0.6, -0.2, 2.2]
  - [0, 0.42, 2.6]
  - [0, 1.02, 2.6]
  - [0, 1.62, 2.6]
  - [1, 4.35, 1.5]
  - [1.6, 4.35, 1.5]
  - [2.2, 4.35, 1.5]
  - [3.8, 2, 1]
  - [3.2, 0.57, 1]
  - [3.2, -0.03, 1]
  - [3.2, -0.63, 1]
  - [4.2, -4.25, 1.5]
  - [4.8, -4.25, 1.5]
  - [5.4, -4.25, 1.5]
  - [6.4, -1.98, 2.3]
  - [6.4, -1.38, 2.3]
  - [6.4, -0.78, 2.3]
  - [5.8, 1.6, 2.8]
  - [6.4, 2.9, 3.2]
  - [6.4, 3.5, 3.2]
  - [6.4, 4.1, 3.2]
