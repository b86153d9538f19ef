"""Evaluation of the model against an independent ground truth (SPEC §4).

The model reasons with PyBullet; the "real world" here is MuJoCo simulating the
true, noise-free state, with the anisotropic noise the paper measured (Table I).

- :mod:`.mujoco_engine`: the ground-truth :class:`~cobra_ppm.core.physics.Simulator`.
- :mod:`.noise`: the world's noise and the model's noise configurations.
- :mod:`.towers`: random tower generators for the two tasks.
- :mod:`.scores`: pure classification and calibration metrics of the model's scores.
- :mod:`.runner`: cases over a spawn process pool (one Reasoner and MuJoCo per worker).
- :mod:`.model_target`: where the model's queries go (this process, or a deployed service).
- :mod:`.stability_task`, :mod:`.action_task`, :mod:`.counterfactual_task`,
  :mod:`.build_task`, :mod:`.simgap`, :mod:`.heatmap`: the protocols;
  :mod:`.oracle`, :mod:`.action_oracle`: their ceilings.
- :mod:`.results`: seeds and the reports' JSON; :mod:`.plots`: the PNG figures.
"""
