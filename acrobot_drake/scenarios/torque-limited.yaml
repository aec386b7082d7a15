# The paper's experiment with a motor that saturates at 3 N*m (the LQR asks for
# 5.5 N*m at t = 0). LQR and the paper's MPC are clipped; mpc plans with the limit.
name: torque-limited
description: "|u| <= 3 N*m: clipped LQR against the MPC that plans with the limit"
torque_limit: 3.0
