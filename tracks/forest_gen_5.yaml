description: "Generalization set, training track: east centre, north lane."
scene: forest
train: true
eval: false
start:
  position: [1.7, 3.1, 1.5]
  yaw_deg: 37.875
waypoints:
  - position: [8, 8, 2]
    direction: [1, 0.07, 0]
    tolerance: 1
  - position: [14, 3.9, 1.5]
    direction: [1, 0, 0.04]
    tolerance: 1
  - position: [20, 8, 2.5]
    direction: [0.99, 0.11, 0]
    tolerance: 1
  - position: [26.5, 5.3, 1.5]
    direction: [0.91, -0.38, -0.14]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [1.7, 3.1, 1.5]
  - [6.6, 6.6, 2]
  - [7.401, 7.958, 2]
  - [8, 8, 2]
  - [8.599, 8.042, 2]
  - [13.4, 3.9, 1.476]
  - [14, 3.9, 1.5]
  - [14.6, 3.9, 1.524]
  - [19.404, 7.934, 2.5]
  - [20, 8, 2.5]
  - [20.596, 8.066, 2.5]
  - [23.2, 7.8, 1.6]
  - [25.952, 5.529, 1.584]
  - [26.5, 5.3, 1.5]
  - [27.048, 5.071, 1.416]
