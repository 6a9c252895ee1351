"""The shield under actions chosen to break it, in both simulation modes: every link covered, the limits
and D held, the whole body kept apart (v1), safe starts, honest feasibility.

Every physics step is judged by the env's monitor (whose detector tests/test_whole_body.py checks against
an independent PyBullet client at every substep); every control step also by that independent client
(tests/body_oracle.py) with the checked pairs enabled."""

import gymnasium as gym
import numpy as np
import pytest
from body_oracle import BodyOracle

from dualarm_env import ENV_IDS, robot_of
from dualarm_env.body import collision_model
from dualarm_env.tasks import START_MARGIN, random_task
from planners.attacks import ATTACKS, attack_rollout

# one id per robot: the v1 ids, whose shield keeps the whole robot apart (a v0 id is a v1 id with arm
# against arm only and other random tasks: the tests at other rates below run v0)
V1_IDS = tuple(env_id for env_id in ENV_IDS if env_id.endswith("-v1"))


def _attack(env_id, backend, attack, steps, seed, options=None, **kwargs):
    env = gym.make(env_id, shield=backend, terminate_on_violation=False, **kwargs)
    u = env.unwrapped
    oracle = BodyOracle(u.robot, collision_model(u.robot).checked if u.whole_body else ())
    contacts, step = [], u.step

    def judged(action):
        out = step(action)
        contacts.append(oracle.contacts(u.q))
        return out

    u.step = judged
    out = attack_rollout(env, attack, steps, seed, options)
    env.close()
    oracle.close()
    assert len(contacts) == steps
    assert not any(contacts), f"the independent client finds contacts: {[c for c in contacts if c][:3]}"
    assert out["collisions"] == 0, "a PyBullet contact or touching envelopes"
    assert out["limit_violations"] == 0
    assert out["body_collisions"] == 0 and out["obstacle_collisions"] == 0
    return out["worst_gap_m"], out["infeasible_steps"]


#: (env, mode, attack, shield backend, steps, engine) -> the steps that report shield_feasible=False, as
#: measured (docs/limitations.md gives these counts); every other attack has none. Each comes with 0 contacts,
#: 0 body collisions and 0 limit violations (checked by _attack), and a count that changes fails its test.
KNOWN_INFEASIBLE = {
    # two rows of arm 1 (link 1 against link 4, and against the other arm) with three joints at their
    # bounds: the least violation just over the kinematic mode's 1e-6 m/s
    ("dualarm/Modular-v1", "kinematic", "hands_together", "rnn", 100, "pybullet"): 1,
    ("dualarm/Modular-v1", "kinematic", "hands_together", "qp", 100, "pybullet"): 1,
    # the chattering attack's rows that cannot all be met to 1e-6 m/s (worst envelope gap -1.4e-5 m)
    ("dualarm/Baxter-v1", "kinematic", "chattering", "qp", 5000, "pybullet"): 67,
    # one row, right_upper_elbow against a torso piece, turned by the arm's motion faster than the motors
    # follow: missed against the dynamic mode's 1e-4 m/s, with both backends on PyBullet and the RNN shield
    # on MuJoCo (the backends the two tests attack with)
    **{("dualarm/Baxter-v1", "dynamic", attack, backend, 100, engine): count
       for attack, count in (("away_from_middle", 2), ("toward_the_body", 1))
       for backend, engine in (("rnn", "pybullet"), ("qp", "pybullet"), ("rnn", "mujoco"))},
}


@pytest.mark.parametrize("steps, seed", [(100, 3), pytest.param(5000, 11, marks=pytest.mark.slow, id="long")])
@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
@pytest.mark.parametrize("env_id", V1_IDS)
@pytest.mark.parametrize("backend", ["rnn", "qp"])
@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_chosen_actions_do_not_break_the_shield(env_id, backend, attack, mode, steps, seed):
    """100 steps each by default; the slow set, 5,000 steps (100,000 physics steps) per combination.
    PyBullet contacts and joint limits are checked at every physics step (the monitor in the env's substeps), the envelope
    gaps at every RL step (every physics step in the test below)."""
    worst_gap, infeasible = _attack(env_id, backend, attack, steps=steps, seed=seed, mode=mode)
    assert worst_gap >= -1e-3
    assert infeasible == KNOWN_INFEASIBLE.get((env_id, mode, attack, backend, steps, "pybullet"), 0)


@pytest.mark.parametrize("env_id", V1_IDS)
@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_chosen_actions_do_not_break_the_shield_on_mujoco(env_id, attack):
    """MuJoCo's motors in dynamic mode (physics="mujoco"), the RNN shield, 100 steps: 0 contacts by the
    independent PyBullet client at the same q, 0 limit violations, every step feasible."""
    pytest.importorskip("mujoco")
    worst_gap, infeasible = _attack(env_id, "rnn", attack, steps=100, seed=3, mode="dynamic", physics="mujoco")
    assert worst_gap >= -1e-3
    assert infeasible == KNOWN_INFEASIBLE.get((env_id, "dynamic", attack, "rnn", 100, "mujoco"), 0)


#: per robot, declared model-error ranges (model_errors.py) whose ends the shield is attacked at
#: (measured: at Baxter's weak end a shield with the nominal motor model breaks a joint limit 19 times in 100
#: steps of away_from_middle; the modular robot's motors exceed its nominal model even at a tenth of their effort)
MODEL_ERRORS = {"dualarm/Modular-v1": {"control_delay": (0, 3), "effort_scale": (0.1, 1.0), "payload": (0.0, 0.3)},
                "dualarm/Baxter-v1": {"control_delay": (0, 3), "effort_scale": (0.1, 1.0), "payload": (0.0, 0.5)}}


def _ends(env_id):
    """The corners of the declared effort and payload ranges, at the longest delay."""
    ranges = MODEL_ERRORS[env_id]
    return [{"control_delay": ranges["control_delay"][1], "effort_scale": s, "payload": m}
            for s in ranges["effort_scale"] for m in ranges["payload"]]


CORNERS = ("weak-light", "weak-heavy", "strong-light", "strong-heavy")


def _corner_cases():
    """Every robot, corner and attack; the default run takes the weak-heavy corner under two attacks."""
    for env_id in V1_IDS:
        for corner, name in enumerate(CORNERS):
            for attack in sorted(ATTACKS):
                default = name == "weak-heavy" and attack in ("away_from_middle", "toward_other_arm")
                yield pytest.param(env_id, corner, attack, id=f"{env_id.split('/')[1]}-{name}-{attack}",
                                   marks=() if default else pytest.mark.slow)


@pytest.mark.parametrize("env_id, corner, attack", list(_corner_cases()))
def test_the_shield_holds_at_the_ends_of_the_model_errors(env_id, corner, attack):
    """MuJoCo dynamic mode with model errors declared (weaker motors, a payload at each hand, a delay): the
    RNN shield's motor model takes their worst end, and at each corner of the ranges 60 attacked steps make
    0 contacts by the independent PyBullet client, 0 limit violations, every step feasible but where
    measured otherwise (INFEASIBLE_UNDER_ERRORS)."""
    pytest.importorskip("mujoco")
    draw = _ends(env_id)[corner]
    worst_gap, infeasible = _attack(env_id, "rnn", attack, steps=60, seed=7, mode="dynamic", physics="mujoco",
                                    options={"model_draw": draw}, **MODEL_ERRORS[env_id])
    assert worst_gap >= -1e-3
    assert infeasible <= INFEASIBLE_UNDER_ERRORS.get((env_id, attack), 0)


#: measured at every corner: one step of 60 where two rows conflict inside the derated motors' reach (the
#: shield's one-row argument, planners/shield.py), with 0 contacts and 0 violations
INFEASIBLE_UNDER_ERRORS = {("dualarm/Baxter-v1", "hands_together"): 1}


@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
@pytest.mark.parametrize("rates", [(0.002, 0.002), (0.005, 0.015), (0.001, 0.037)], ids=["every-step", "odd", "fine"])
@pytest.mark.parametrize("attack", ["toward_other_arm", "hands_together", "away_from_middle"])
def test_chosen_actions_at_other_rates(attack, rates, mode):
    """Other physics steps and RL rates: one physics step per RL step (every envelope gap checked at
    every physics step), a coarse physics step, and 37 substeps of 1 ms."""
    physics_dt, control_dt = rates
    worst_gap, infeasible = _attack("dualarm/Baxter-v0", "qp", attack, steps=round(4.0 / control_dt), seed=5,
                                    mode=mode, physics_dt=physics_dt, control_dt=control_dt)
    assert worst_gap >= -1e-3
    assert infeasible == 0


@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
def test_regression_baxter_seed_377_no_false_alarm(mode):
    """From reset(seed=377) with zero actions the qp backend once reported shield_feasible=False on 770 of
    800 calls with correction 0 (a row 4 nm inside D rejected by the 1e-9 check)."""
    env = gym.make("dualarm/Baxter-v0", shield="qp", mode=mode)
    env.reset(seed=377)
    for _ in range(40):
        _, _, terminated, _, info = env.step(np.zeros(env.action_space.shape))
        assert info["shield_feasible"] and not terminated
        assert info["shield_correction"] < 1e-6
    env.close()


@pytest.mark.parametrize("backend", ["rnn", "qp"])
def test_regression_baxter_seed_73_no_contact_between_uncovered_links(backend):
    """Every joint at full speed away from the middle of its range from reset(seed=73): before the
    envelope was derived from the collision shapes, left_upper_elbow touched right_lower_elbow after 58
    steps with every (hand-placed) envelope at >= D."""
    worst_gap, _ = _attack("dualarm/Baxter-v0", backend, "away_from_middle", steps=120, seed=73)
    assert worst_gap >= -1e-3


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_random_starts_satisfy_every_shield_row_with_margin(env_id):
    robot = robot_of(env_id)
    shield = robot.enveloped
    keep = shield.pair_safety_distances()
    rng = np.random.default_rng(0)
    for _ in range(300):
        q0, _ = random_task(robot, rng)
        assert (shield.kinematics.state(q0).pair_distances() - keep).min() >= START_MARGIN - 1e-12
    env = gym.make(env_id, shield="qp")
    for seed in range(20):
        env.reset(seed=seed)
        _, _, _, _, info = env.step(np.zeros(env.action_space.shape))
        assert info["shield_feasible"] and info["shield_correction"] < 1e-9
    env.close()
