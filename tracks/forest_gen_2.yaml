description: "Generalization set, training track: west centre, south lane."
scene: forest
train: true
eval: false
start:
  position: [-28, -8, 1.5]
  yaw_deg: 33.6901
waypoints:
  - position: [-22, -4, 2]
    direction: [1, 0.01, 0]
    tolerance: 1
  - position: [-15.7, -7.9, 1.5]
    direction: [1, 0, 0.04]
    tolerance: 1
  - position: [-10, -4, 2.5]
    direction: [1, 0.08, 0]
    tolerance: 1
  - position: [-4, -7, 1.5]
    direction: [0.89, -0.44, -0.15]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-28, -8, 1.5]
  - [-22.6, -4.006, 2]
  - [-22, -4, 2]
  - [-21.4, -3.994, 2]
  - [-16.3, -7.9, 1.476]
  - [-15.7, -7.9, 1.5]
  - [-15.1, -7.9, 1.524]
  - [-10.598, -4.048, 2.5]
  - [-10, -4, 2.5]
  - [-9.402, -3.952, 2.5]
  - [-5.2, -6.6, 1.6]
  - [-4.532, -6.737, 1.59]
  - [-4, -7, 1.5]
  - [-3.468, -7.263, 1.41]
