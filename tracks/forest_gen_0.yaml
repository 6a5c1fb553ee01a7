description: "Generalization set, training track: south-west corner."
scene: forest
train: true
eval: false
start:
  position: [-28, -18, 1.5]
  yaw_deg: 31.4296
waypoints:
  - position: [-22.6, -14.7, 1.5]
    direction: [1, 0, 0.04]
    tolerance: 1
  - position: [-16, -18, 2]
    direction: [1, 0.06, 0]
    tolerance: 1
  - position: [-10, -14, 1.5]
    direction: [1, 0.08, -0.04]
    tolerance: 1
  - position: [-4, -17, 1.5]
    direction: [0.89, -0.45, 0]
    tolerance: 1
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-28, -18, 1.5]
  - [-23.2, -14.7, 1.476]
  - [-22.6, -14.7, 1.5]
  - [-22, -14.7, 1.524]
  - [-21.2, -14, 2]
  - [-16.6, -17.4, 2]
  - [-16.599, -18.036, 2]
  - [-16, -18, 2]
  - [-15.401, -17.964, 2]
  - [-13.2, -17.8, 1.6]
  - [-10.6, -14.8, 1.6]
  - [-10.598, -14.048, 1.524]
  - [-10, -14, 1.5]
  - [-9.402, -13.952, 1.476]
  - [-4.535, -16.729, 1.5]
  - [-4, -17, 1.5]
  - [-3.465, -17.271, 1.5]
