# Meldis's initial camera for the side-by-side replay (compare --meldis):
#   python -m pydrake.visualization.meldis -p 7000 --meshcat-params acrobot_drake/meldis_camera.yaml
# MeshcatParams (Drake): the default camera's position, in Meshcat's y-up frame
# [x, z, -y] of Drake's world; it looks at the origin, the middle of the row of
# shoulders. This is world (4.5, -5.5, 2.5) m: across the swing plane (x-z) and
# turned toward +x, so the acrobots (along y) stand apart on screen.
initial_properties:
  - path: /Cameras/default/rotated/<object>
    property: position
    value: [4.5, 2.5, 5.5]
