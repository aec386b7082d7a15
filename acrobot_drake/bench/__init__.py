"""``python -m acrobot_drake.bench``: every MPC formulation and peer on the same QP states (:mod:`.run`)."""
