description: "Generalization set, training track: west centre, north lane."
scene: forest
train: true
eval: false
start:
  position: [-28, 3, 1.5]
  yaw_deg: 33.6901
waypoints:
  - position: [-22, 7, 1.5]
    direction: [1, 0, 0.04]
    tolerance: 1
  - position: [-16, 3, 2]
    direction: [1, 0.08, 0]
    tolerance: 1
  - position: [-10, 8, 1.5]
    direction: [0.99, 0.13, 0]
    tolerance: 1
  - position: [-4, 4.6, 2]
    direction: [0.87, -0.49, 0.07]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-28, 3, 1.5]
  - [-25.2, 6, 1.4]
  - [-22.6, 7, 1.476]
  - [-22, 7, 1.5]
  - [-21.4, 7, 1.524]
  - [-16.598, 2.952, 2]
  - [-16, 3, 2]
  - [-15.402, 3.048, 2]
  - [-11.6, 5.6, 1.4]
  - [-10.595, 7.922, 1.5]
  - [-10, 8, 1.5]
  - [-9.405, 8.078, 1.5]
  - [-4.522, 4.894, 1.958]
  - [-4, 4.6, 2]
  - [-3.478, 4.306, 2.042]
