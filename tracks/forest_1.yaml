description: "Diagonal run south-west to north-east with a climb and a descent."
scene: forest
train: false
eval: false
start:
  position: [-27, -17, 1.2]
  yaw_deg: 33.6901
waypoints:
  - position: [-15, -9, 2.5]
    direction: [0.83, 0.55, 0.1]
    tolerance: 1
  - position: [-3, -1, 4]
    direction: [0.83, 0.56, 0]
    tolerance: 1
  - position: [10, 8, 2.5]
    direction: [0.84, 0.54, -0.08]
    tolerance: 1
  - position: [25, 17, 1.2]
    direction: [0.85, 0.51, -0.07]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-27, -17, 1.2]
  - [-20, -11, 2.4]
  - [-15.498, -9.33, 2.44]
  - [-15, -9, 2.5]
  - [-14.502, -8.67, 2.56]
  - [-10.4, -5, 3.4]
  - [-3.497, -1.336, 4]
  - [-3, -1, 4]
  - [-2.503, -0.664, 4]
  - [4.4, 4.6, 2.6]
  - [8.6, 7.8, 2.6]
  - [9.497, 7.677, 2.548]
  - [10, 8, 2.5]
  - [10.503, 8.323, 2.452]
  - [18.8, 13.2, 1.4]
  - [21.8, 14.8, 1.4]
  - [24.487, 16.692, 1.242]
  - [25, 17, 1.2]
  - [25.513, 17.308, 1.158]
