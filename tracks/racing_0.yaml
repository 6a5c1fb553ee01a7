description: "Two ground-floor gates, climb through the east floor opening, two upper gates, dive through the west opening."
scene: racing
train: false
eval: false
start:
  position: [-13, -8.5, 1.5]
  yaw_deg: 10
waypoints:
  - position: [-10.05, -6.99, 1.6]
    direction: [1, 0.04, 0]
    tolerance: 0.5
  - position: [0.57, -4.3, 1.6]
    direction: [0.74, 0.67, 0]
    tolerance: 0.5
  - position: [7.15, -5.21, 4.15]
    direction: [0, 0, 1]
    tolerance: 1
  - position: [4.76, 0.84, 5.9]
    direction: [-0.77, -0.64, 0]
    tolerance: 0.5
  - position: [-11.52, -3.09, 5.9]
    direction: [-0.94, -0.35, 0]
    tolerance: 0.5
  - position: [-5.43, -2.57, 4.15]
    direction: [0, 0, -1]
    tolerance: 1
  - position: [-2, -6, 1.5]
    direction: [0.62, -0.62, -0.48]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-13, -8.5, 1.5]
  - [-10.65, -7.014, 1.6]
  - [-10.05, -6.99, 1.6]
  - [-9.45, -6.966, 1.6]
  - [0.125, -4.703, 1.6]
  - [0.57, -4.3, 1.6]
  - [1.015, -3.897, 1.6]
  - [7.15, -5.21, 3.55]
  - [7.15, -5.21, 4.15]
  - [7.15, -5.21, 4.75]
  - [5.8, 0.8, 5.6]
  - [5.221, 1.224, 5.9]
  - [4.76, 0.84, 5.9]
  - [4.299, 0.456, 5.9]
  - [-10.958, -2.881, 5.9]
  - [-11.52, -3.09, 5.9]
  - [-12.082, -3.299, 5.9]
  - [-5.43, -2.57, 4.75]
  - [-5.43, -2.57, 4.15]
  - [-5.43, -2.57, 3.55]
  - [-2.372, -5.628, 1.788]
  - [-2, -6, 1.5]
  - [-1.628, -6.372, 1.212]
