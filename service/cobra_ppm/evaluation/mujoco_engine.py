"""MuJoCo ground truth: the "real world" of the evaluation (SPEC §4).

The model simulates with PyBullet; the truth it is scored against comes from a
different engine, as the paper's came from Gazebo. :class:`MuJoCoSimulator` is a
:class:`~cobra_ppm.core.physics.Simulator`: each start state of a
:class:`~cobra_ppm.core.physics.RolloutBatch` becomes a world of free boxes on a
plane (same sizes, masses, frictions, gravity, horizon) and is judged with the same
:func:`~cobra_ppm.core.physics.verdict`.

Settings (see docs/evaluation.md for the measurements behind them):

- The MJCF is built in memory, once per block signature (sizes, masses,
  frictions); every start state then starts from ``mj_resetData``, so a rollout
  does not depend on what ran before it.
- Contacts are stiffer than MuJoCo's default (time constant 5 ms instead of
  20 ms): with the default a cube whose centre of mass is 1 mm inside the edge of
  the one below rocks over the soft edge and falls; at 5 ms the tipping offset of
  two 7.5 cm cubes is 3.70-3.74 cm (rigid bodies: 3.75 cm).
- Time step ``1 / (rate_hz * substeps)``, default 2 substeps (480 Hz): MuJoCo
  needs the contact time constant to be at least two steps, which 240 Hz
  (4.2 ms) breaks; at 480 Hz verdicts on 300 random 3-block towers agree with a
  1920 Hz run on 300 of 300 (240 Hz: 291 of 300). The verdict is taken after
  ``horizon``, as in the model.
- Elliptic friction cones with ``impratio`` 10, so that static friction holds
  (pyramidal cones let resting boxes creep); friction of a contact is the larger
  of the two geoms' (MuJoCo's rule), the table has ``config.table_friction``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from cobra_ppm.core.physics import REFERENCE, RolloutBatch, RolloutOptions, RolloutResult, verdict
from cobra_ppm.core.types import PhysicsConfig

DEFAULT_SUBSTEPS = 2
# Contact time constant (s) of MuJoCo's soft constraints; the default 0.02 is soft
# enough that a cube with its centre of mass 1 mm inside the edge of the one below
# rocks over, stiffer contacts put the tipping edge where rigid bodies have it.
DEFAULT_CONTACT_TIMECONST = 0.005


def _xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q[..., 3:4], q[..., 0:3]], axis=-1)


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def tower_mjcf(
    sizes: np.ndarray,
    masses: np.ndarray,
    frictions: np.ndarray,
    config: PhysicsConfig,
    substeps: int = DEFAULT_SUBSTEPS,
    contact_timeconst: float = DEFAULT_CONTACT_TIMECONST,
) -> str:
    """The MJCF text of a plane and one free box per block (sizes are full edges)."""
    timestep = 1.0 / (config.rate_hz * substeps)
    bodies = []
    for i, (size, mass, friction) in enumerate(zip(sizes, masses, frictions, strict=True)):
        hx, hy, hz = (float(s) / 2 for s in size)
        bodies.append(
            f'<body name="block{i}" pos="0 0 {1 + i}"><freejoint/>'
            f'<geom type="box" size="{hx} {hy} {hz}" mass="{float(mass)}" '
            f'friction="{float(friction)} 0.005 0.0001"/></body>'
        )
    return (
        '<mujoco model="tower">'
        f'<default><geom solref="{contact_timeconst} 1"/></default>'
        f'<option timestep="{timestep}" gravity="0 0 {config.gravity}" '
        'cone="elliptic" impratio="10"/>'
        "<worldbody>"
        f'<geom name="table" type="plane" size="0 0 1" '
        f'friction="{config.table_friction} 0.005 0.0001"/>'
        f"{''.join(bodies)}"
        "</worldbody></mujoco>"
    )


@dataclass
class MuJoCoSimulator:
    """Ground-truth rollouts in MuJoCo; one compiled model per block signature."""

    config: PhysicsConfig = field(default_factory=PhysicsConfig)
    substeps: int = DEFAULT_SUBSTEPS
    contact_timeconst: float = DEFAULT_CONTACT_TIMECONST
    _models: dict[bytes, tuple[mujoco.MjModel, mujoco.MjData]] = field(
        default_factory=dict, repr=False
    )

    @property
    def steps(self) -> int:
        """MuJoCo steps per rollout: the horizon at ``rate_hz * substeps``."""
        return round(self.config.horizon * self.config.rate_hz * self.substeps)

    def _world(self, batch: RolloutBatch) -> tuple[mujoco.MjModel, mujoco.MjData]:
        key = (
            np.concatenate([batch.sizes.ravel(), batch.masses, batch.frictions])
            .astype(np.float64)
            .tobytes()
        )
        if key not in self._models:
            xml = tower_mjcf(
                batch.sizes,
                batch.masses,
                batch.frictions,
                self.config,
                self.substeps,
                self.contact_timeconst,
            )
            model = mujoco.MjModel.from_xml_string(xml)
            self._models[key] = (model, mujoco.MjData(model))
        return self._models[key]

    def simulate(self, batch: RolloutBatch, index: int) -> tuple[np.ndarray, np.ndarray]:
        """End positions (B, 3) and orientations (B, 4, xyzw) of start state ``index``."""
        model, data = self._world(batch)
        mujoco.mj_resetData(model, data)
        qpos = np.concatenate(
            [batch.positions[index], _xyzw_to_wxyz(batch.orientations[index])], axis=-1
        )
        data.qpos[:] = qpos.ravel()
        mujoco.mj_step(model, data, nstep=self.steps)
        end = data.qpos.reshape(batch.n_blocks, 7)
        return end[:, :3].copy(), _wxyz_to_xyzw(end[:, 3:])

    def rollout(self, batch: RolloutBatch, options: RolloutOptions = REFERENCE) -> RolloutResult:
        """Simulate every start state for the horizon; IsStable verdict of each.

        The ground truth takes no shortcut and no share: ``options`` is ignored."""
        stable = np.zeros(batch.count, dtype=bool)
        displacement = np.zeros(batch.count)
        tilt = np.zeros(batch.count)
        for m in range(batch.count):
            end_pos, end_orn = self.simulate(batch, m)
            stable[m], displacement[m], tilt[m] = verdict(
                self.config, batch.rest_positions[m], batch.orientations[m], end_pos, end_orn
            )
        return RolloutResult(stable, displacement, tilt, np.full(batch.count, self.steps))

    def close(self) -> None:
        self._models.clear()
