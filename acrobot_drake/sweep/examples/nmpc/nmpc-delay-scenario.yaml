# The torque-limited scenario with an NMPC instance that compensates a one-period computation
# delay (plans from the state one period ahead); the base of nmpc-robustness-delay.yaml (run from the repository root).
name: nmpc-delay
description: "|u| <= 3 N*m, with nmpc_delay: the NMPC planning from the state one period ahead"
torque_limit: 3.0
controller_configs:
  nmpc_delay: !NmpcConfig {delay_compensation: true}
