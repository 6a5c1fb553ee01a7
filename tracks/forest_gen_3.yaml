description: "Generalization set, evaluation track: east centre, south lane."
scene: forest
train: false
eval: true
start:
  position: [2, -8, 1.5]
  yaw_deg: 33.6901
waypoints:
  - position: [8, -4, 1.5]
    direction: [1, 0, 0.09]
    tolerance: 1
  - position: [13.2, -8, 2.5]
    direction: [1, 0.02, 0]
    tolerance: 1
  - position: [19.6, -3.8, 1.5]
    direction: [1, 0.07, -0.04]
    tolerance: 1
  - position: [26.5, -7, 2]
    direction: [0.91, -0.42, 0.07]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [2, -8, 1.5]
  - [7.402, -4, 1.446]
  - [8, -4, 1.5]
  - [8.598, -4, 1.554]
  - [11.4, -7, 2.2]
  - [12, -7.4, 2.2]
  - [12.6, -8.012, 2.5]
  - [13.2, -8, 2.5]
  - [13.8, -7.988, 2.5]
  - [13.8, -7.4, 1.8]
  - [19.002, -3.842, 1.524]
  - [19.6, -3.8, 1.5]
  - [20.198, -3.758, 1.476]
  - [20.6, -3.2, 2]
  - [25.957, -6.749, 1.958]
  - [26.5, -7, 2]
  - [27.043, -7.251, 2.042]
