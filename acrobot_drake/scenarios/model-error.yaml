# Controllers designed on the nominal URDF; the simulated plant's link 2 is 20%
# heavier (mass and central inertia). Its centre of mass is where the model says.
name: model-error
description: "the plant's link 2 is 20% heavier than the nominal URDF the controllers are designed on"
model_error:
  mass_scale: [1.0, 1.2]
  com_scale: [1.0, 1.0]
  inertia_scale: [1.0, 1.0]
