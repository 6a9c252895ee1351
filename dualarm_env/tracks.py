"""The benchmark's tracks: Gymnasium ids where the local planner is not the optimum.

On the v1 ids' random tasks the RNN planner is near-optimal by construction, so learning can at best tie
it there. A track changes what the planner's model or horizon gets wrong:

- ``dualarm/BaxterCrossing-v1``: Baxter-v1 on the crossing tasks (``task="crossing"``, crossing.py): one
  circle through both hands makes them swap sides, where a local velocity-level QP stalls and a policy that
  sees the whole episode could reconfigure early.
- ``dualarm/ModularDynamic-v1``, ``dualarm/BaxterDynamic-v1``: the v1 ids in dynamic mode on MuJoCo with
  model errors the planner does not know (model_errors.py): actions reach the motors 4 control steps
  (160 ms) late, the motors have half their efforts and each hand carries a payload (0.2 kg on the modular
  robot, 1 kg on Baxter). There the RNN planner behind the shield returns 7.8 and 11.9 less than at the
  nominal model (scripts/track_settings.py, 16 held-out tasks each, docs/tracks.md); the delay costs it
  the most, the weaker motors and the payloads < 1.5 each alone.

Each track is its base id with its own defaults (``TRACKS``); ``TRACK_IDS`` lists them (``ENV_IDS`` holds
the robots' own ids).
"""

from __future__ import annotations

from dualarm_env.robots.registry import register_variant

#: track id -> (its base id, the defaults it sets on top of the base's)
TRACKS = {
    "dualarm/BaxterCrossing-v1": ("dualarm/Baxter-v1", {"task": "crossing"}),
    "dualarm/ModularDynamic-v1": ("dualarm/Modular-v1", {"mode": "dynamic", "physics": "mujoco", "control_delay": 4,
                                                        "effort_scale": 0.5, "payload": 0.2}),
    "dualarm/BaxterDynamic-v1": ("dualarm/Baxter-v1", {"mode": "dynamic", "physics": "mujoco", "control_delay": 4,
                                                      "effort_scale": 0.5, "payload": 1.0}),
}
for _env_id, (_base, _kwargs) in TRACKS.items():
    register_variant(_env_id, _base, _kwargs)

TRACK_IDS = tuple(TRACKS)
