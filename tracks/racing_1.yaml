description: "Start upstairs: two upper gates, dive through the east opening, two ground-floor gates."
scene: racing
train: false
eval: false
start:
  position: [-13, -7, 5.9]
  yaw_deg: 60
waypoints:
  - position: [-11.52, -3.09, 5.9]
    direction: [0.94, 0.35, 0]
    tolerance: 0.5
  - position: [4.76, 0.84, 5.9]
    direction: [0.77, 0.64, 0]
    tolerance: 0.5
  - position: [7.15, -5.21, 4.15]
    direction: [0, 0, -1]
    tolerance: 1
  - position: [6.3, 1.13, 1.6]
    direction: [0.15, 0.99, 0]
    tolerance: 0.5
  - position: [-12.08, 5.05, 1.6]
    direction: [-0.98, 0.22, 0]
    tolerance: 0.5
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-13, -7, 5.9]
  - [-12.082, -3.299, 5.9]
  - [-11.52, -3.09, 5.9]
  - [-10.958, -2.881, 5.9]
  - [4.299, 0.456, 5.9]
  - [4.76, 0.84, 5.9]
  - [5.221, 1.224, 5.9]
  - [6.2, -0.4, 5.4]
  - [7.15, -5.21, 4.75]
  - [7.15, -5.21, 4.15]
  - [7.15, -5.21, 3.55]
  - [6.21, 0.537, 1.6]
  - [6.3, 1.13, 1.6]
  - [6.39, 1.723, 1.6]
  - [2.6, 4.8, 1.6]
  - [-11.495, 4.919, 1.6]
  - [-12.08, 5.05, 1.6]
  - [-12.665, 5.181, 1.6]
