description: "South down the cross hallway, west along the main hallway, into a south-west room and out again."
scene: office
train: false
eval: false
start:
  position: [-3.56, 8.2, 1.5]
  yaw_deg: -90
waypoints:
  - position: [-3.56, 3, 1.5]
    direction: [0, -1, 0]
    tolerance: 0.6
  - position: [-3.56, 0, 1.5]
    direction: [-0.63, -0.78, 0]
    tolerance: 0.6
  - position: [-6, 0, 1.5]
    direction: [-0.95, -0.28, -0.1]
    tolerance: 0.6
  - position: [-7.26, -1.08, 1.1]
    direction: [0, -1, 0]
    tolerance: 0.3
  - position: [-12.91, -1.08, 1.1]
    direction: [0, 1, 0]
    tolerance: 0.3
  - position: [-14, 0, 1.5]
    direction: [-0.69, 0.68, 0.25]
    tolerance: 0.6
# Planned by `mjquad track plan`: clearance = collision radius 0.25 m + margin 0.15 m, grid 0.2 m.
guiding_path:
  - [-3.56, 8.2, 1.5]
  - [-3.56, 3.6, 1.5]
  - [-3.56, 3, 1.5]
  - [-3.56, 2.4, 1.5]
  - [-3.183, 0.467, 1.5]
  - [-3.56, 0, 1.5]
  - [-3.937, -0.467, 1.5]
  - [-5.427, 0.169, 1.56]
  - [-6, 0, 1.5]
  - [-6.573, -0.169, 1.44]
  - [-7.26, -0.48, 1.1]
  - [-7.26, -1.08, 1.1]
  - [-7.26, -1.68, 1.1]
  - [-7.4, -0.4, 1]
  - [-13, -0.6, 1]
  - [-12.91, -1.68, 1.1]
  - [-12.91, -1.08, 1.1]
  - [-12.91, -0.48, 1.1]
  - [-13.586, -0.408, 1.35]
  - [-14, 0, 1.5]
  - [-14.414, 0.408, 1.65]
