# The torque-limited scenario with a one-period computation delay in the loop (the torque
# computed at t_k acts on [t_{k+1}, t_{k+2})) and the delay-compensating NMPC instance
# nmpc_delay; the base of nmpc-roa-delay.yaml.
name: nmpc-delayed-loop
description: "|u| <= 3 N*m with a one-period computation delay; nmpc_delay plans one period ahead"
torque_limit: 3.0
computation_delay: true
controller_configs:
  nmpc_delay: !NmpcConfig {delay_compensation: true}
