"""Random states shared by the planner and shield tests."""


from dualarm_env import ROBOTS

ROBOT_NAMES = tuple(ROBOTS)


def near_contact(robot, rng, window=0.03, below=0.0, margin=0.2, shield=False):
    """A configuration whose closest key points (the shield's envelope if ``shield``) are between
    D - below and D + window apart; joints ``margin`` inside their limits (negative: beyond them)."""
    lo, hi, _ = robot.limits
    kinematics = robot.shield_robot.kinematics if shield else robot.kinematics
    while True:
        q = rng.uniform(lo + margin, hi - margin)
        d = kinematics.state(q).pair_distances().min() - robot.safety_distance
        if -below < d < window:
            return q
