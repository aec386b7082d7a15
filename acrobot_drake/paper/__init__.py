"""The paper this project reproduces: its reported numbers (:mod:`.reported`) and
the study of its MPC's input weight (:mod:`.weights`, ``python -m acrobot_drake.paper_weights``)."""
