# Meldis's initial camera for the side-by-side replay (compare --meldis):
#   python -m pydrake.visualization.meldis -p 7000 --meshcat-params acrobot_drake/viz/meldis_camera.yaml
# Written by acrobot_drake.viz.camera.meldis_params_yaml() (a test checks it is current):
# the camera at world (5.409, -6.446, 1.01) m looks at the origin, the middle of the row of
# pivots, and keeps everything 3 acrobots can reach (upright, hanging or fallen),
# their stands and name plates in view. MeshcatParams (Drake) take the camera's
# position in Meshcat's y-up frame [x, z, -y]. The floor grid moves down to the floor,
# the world triad (among the pivots) is hidden.
initial_properties:
  - path: /Cameras/default/rotated/<object>
    property: position
    value: [5.409, 1.01, 6.446]
  - path: /Grid
    property: position
    value: [0.0, 0.0, -3.298]
  - path: /Axes
    property: visible
    value: false
