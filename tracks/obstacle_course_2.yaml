description: "West half: under the hanging barrier, through the window, back over the low barrier."
scene: obstacle_course
train: false
eval: false
start:
  position: [-3.9, 4.3, 1.2]
  yaw_deg: -90
waypoints:
  - position: [-3.2, 2.34, 1.2]
    direction: [0, -1, 0]
    tolerance: 0.5
  - position: [-3.2, -2, 1.5]
    direction: [-0.48, -0.88, 0.03]
    tolerance: 0.6
  - position: [-4.8, -0.58, 1.29]
    direction: [-1, 0, 0]
    tolerance: 0.15
  - position: [-6.4, 1.5, 2.5]
    direction: [0, 1, 0]
    tolerance: 0.6
  - position: [-5.5, 4.3, 2]
    direction: [0.94, -0.29, 0.15]
    tolerance: 0.5
  - position: [-3.2, 0.5, 3]
    direction: [0.51, -0.83, 0.22]
    tolerance: 0.6
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-3.9, 4.3, 1.2]
  - [-3.2, 2.94, 1.2]
  - [-3.2, 2.34, 1.2]
  - [-3.2, 1.74, 1.2]
  - [-2.913, -1.473, 1.482]
  - [-3.2, -2, 1.5]
  - [-3.487, -2.527, 1.518]
  - [-4.2, -0.58, 1.29]
  - [-4.8, -0.58, 1.29]
  - [-5.4, -0.58, 1.29]
  - [-6, -0.6, 2]
  - [-6.4, 0.9, 2.5]
  - [-6.4, 1.5, 2.5]
  - [-6.4, 2.1, 2.5]
  - [-6.067, 4.475, 1.91]
  - [-5.5, 4.3, 2]
  - [-4.933, 4.125, 2.09]
  - [-3.8, 2.8, 1.4]
  - [-3.6, 1.2, 2]
  - [-3.506, 0.999, 2.868]
  - [-3.2, 0.5, 3]
  - [-2.894, 0.001, 3.132]
