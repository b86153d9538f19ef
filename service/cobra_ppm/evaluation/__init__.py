"""Evaluation of the model against an independent ground truth (SPEC §4).

The model reasons with PyBullet; the "real world" here is MuJoCo simulating the
true, noise-free state, with the anisotropic noise the paper measured (Table I).

- :mod:`.mujoco_engine`: the ground-truth :class:`~cobra_ppm.core.physics.Simulator`.
- :mod:`.noise`: the world's noise and the model's noise configurations.
- :mod:`.towers`: random tower generators for the two tasks.
- :mod:`.metrics`: pure classification and calibration metrics.
- :mod:`.stability_task`, :mod:`.action_task`, :mod:`.simgap`: the protocols.
- :mod:`.plots`: the PNG figures.
"""
