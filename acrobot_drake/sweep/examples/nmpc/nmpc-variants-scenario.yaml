# NMPC configurations tried on the default slice at 3 N*m (docs/nmpc.md); the base scenario of
# nmpc-variants-a.yaml and nmpc-variants-b.yaml (run from the repository root).
name: nmpc-variants
description: "NMPC variants at 3 N*m (a base for nmpc-variants-*.yaml)"
torque_limit: 3.0
controller_configs:
  n75: !NmpcConfig {horizon: 75, h: 0.02}
  n100: !NmpcConfig {horizon: 100, h: 0.02}
  n50h3: !NmpcConfig {horizon: 50, h: 0.03}
  n30: !NmpcConfig {horizon: 30, h: 0.02}
  t10: !NmpcConfig {terminal_scale: 10.0}
  t03: !NmpcConfig {terminal_scale: 0.3}
  r01: !NmpcConfig {r_scale: 0.1}
  r10: !NmpcConfig {r_scale: 10.0}
  r100: !NmpcConfig {r_scale: 100.0}
  sqp2: !NmpcConfig {sqp_iterations: 2}
