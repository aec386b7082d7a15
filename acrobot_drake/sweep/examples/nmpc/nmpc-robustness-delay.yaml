# The one-period delay of nmpc-robustness.yaml against the NMPC that models it (nmpc_delay:
# delay_compensation, planning from the state one period ahead), from the same 17 starts at 3 N*m.
# Delay 0 shows what the compensation costs where there is no delay (it is then wrong).
name: nmpc-robustness-delay
description: "P(balanced) at 3 N*m against a one-period delay: nmpc and nmpc with delay compensation"
base: acrobot_drake/sweep/examples/nmpc/nmpc-delay-scenario.yaml
duration: 5.0
controllers: [nmpc, nmpc_delay]
torque_limits: [3.0]
grids: []
robustness:
  - name: delay
    field: computation_delay
    values: [0, 1]
    x0:
      # nmpc balances, lqr falls (default grid, 3 N*m)
      - [-0.200, 0.0, 0.4800, 0.0]
      - [-0.150, 0.0, 0.2850, 0.0]
      - [-0.100, 0.0, 0.2700, 0.0]
      - [-0.050, 0.0, 0.0550, 0.0]
      - [0.000, 0.0, -0.0600, 0.0]
      - [0.000, 0.0, 0.0600, 0.0]
      - [0.075, 0.0, -0.2125, 0.0]
      - [0.150, 0.0, -0.2850, 0.0]
      # the band q2 = -2.3 q1 (all balance nominally)
      - [-0.120, 0.0, 0.276, 0.0]
      - [-0.090, 0.0, 0.207, 0.0]
      - [-0.060, 0.0, 0.138, 0.0]
      - [-0.030, 0.0, 0.069, 0.0]
      - [0.000, 0.0, 0.000, 0.0]
      - [0.030, 0.0, -0.069, 0.0]
      - [0.060, 0.0, -0.138, 0.0]
      - [0.090, 0.0, -0.207, 0.0]
      - [0.120, 0.0, -0.276, 0.0]
