"""The benchmark's tracks: Gymnasium ids where the local planner is not the optimum.

On the v1 ids' random tasks the RNN planner is near-optimal by construction, so learning can at best tie
it there. A track changes what the planner's model or horizon gets wrong:

- ``dualarm/BaxterCrossing-v1``: Baxter-v1 on the crossing tasks (``task="crossing"``, crossing.py): one
  circle through both hands makes them swap sides, where a local velocity-level QP stalls and a policy that
  sees the whole episode could reconfigure early.

Each track is its base id with its own defaults (``TRACKS``); ``TRACK_IDS`` lists them (``ENV_IDS`` holds
the robots' own ids).
"""

from __future__ import annotations

from dualarm_env.robots.registry import register_variant

#: track id -> (its base id, the defaults it sets on top of the base's)
TRACKS = {
    "dualarm/BaxterCrossing-v1": ("dualarm/Baxter-v1", {"task": "crossing"}),
}
for _env_id, (_base, _kwargs) in TRACKS.items():
    register_variant(_env_id, _base, _kwargs)

TRACK_IDS = tuple(TRACKS)
