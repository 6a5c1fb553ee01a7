description: "Generalization set, evaluation track: northern edge."
scene: forest
train: false
eval: true
start:
  position: [-25.6, 16.7, 1.5]
  yaw_deg: -21.0775
waypoints:
  - position: [-16, 13, 1.5]
    direction: [1, 0.01, 0.03]
    tolerance: 1
  - position: [-6, 17, 2]
    direction: [1, 0, 0]
    tolerance: 1
  - position: [4, 13, 1.5]
    direction: [1, -0.01, 0]
    tolerance: 1
  - position: [14, 16.7, 2]
    direction: [0.94, 0.35, 0.05]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-25.6, 16.7, 1.5]
  - [-16.6, 12.994, 1.482]
  - [-16, 13, 1.5]
  - [-15.4, 13.006, 1.518]
  - [-6.6, 16.2, 2]
  - [-6.6, 17, 2]
  - [-6, 17, 2]
  - [-5.4, 17, 2]
  - [-3.6, 15.4, 1.4]
  - [1, 14, 1.4]
  - [3.4, 13.006, 1.5]
  - [4, 13, 1.5]
  - [4.6, 12.994, 1.5]
  - [13.438, 16.491, 1.97]
  - [14, 16.7, 2]
  - [14.562, 16.909, 2.03]
