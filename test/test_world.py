"""The MuJoCo point-robot world: determinism, sensor geometry, rewards, goals, errors."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_bridge.goal_seeking import goal_seeking_theta, mean_return
from sim_bridge.world import OBSERVATION_NAMES, World, WorldConfig, observation_from_sensors

COMPASS = slice(2, 4)
GYRO_Z = 4
MAGNETOMETER = slice(5, 7)
VELOCIMETER = slice(7, 9)


def to_robot_frame(vector, yaw):
    """Rotate a world-frame planar vector into the frame of a robot at yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * vector[0] + s * vector[1], -s * vector[0] + c * vector[1]])


def angle(vector):
    return math.atan2(vector[1], vector[0])


def wrapped(radians):
    return (radians + math.pi) % (2 * math.pi) - math.pi


def rollout(world, steps, seed=0, noise=0.5):
    """Goal seeking plus seeded noise: turns, varies speed and reaches goals."""
    theta = goal_seeking_theta()
    rng = np.random.default_rng(seed)
    obs = world.reset(seed=seed)
    for _ in range(steps):
        action = theta @ obs + rng.normal(0.0, noise, size=2)
        distance = np.linalg.norm(world.goal - world.data.qpos[:2])
        previous = {"goal": world.goal, "distance": distance}
        obs, reward, info = world.step(action)
        yield previous, action, obs, reward, info


# -- determinism --------------------------------------------------------------
def trajectory_bytes(world, seed):
    return b"".join(
        obs.tobytes() + np.float64(reward).tobytes() + world.data.qpos.tobytes()
        for _, _, obs, reward, _ in rollout(world, 300, seed)
    )


def test_same_seed_gives_bit_identical_trajectories():
    first, second = World(seed=7), World(seed=123)
    assert trajectory_bytes(first, 7) == trajectory_bytes(second, 7)
    assert first.goals_reached > 0  # respawns drew from the generator too


def test_different_seeds_differ():
    world = World()
    assert trajectory_bytes(world, 0) != trajectory_bytes(world, 1)


def test_reset_without_seed_continues_the_world_sequence():
    seeded = World(seed=5)
    first, second = seeded.reset(), seeded.reset()
    assert not np.array_equal(first, second)
    assert np.array_equal(World().reset(seed=5), first)
    again = World(seed=5)
    assert np.array_equal(again.reset(), first) and np.array_equal(again.reset(), second)


# -- sensors ------------------------------------------------------------------
def test_gyro_z_equals_hinge_velocity():
    world = World()
    rates = []
    for _, _, obs, _, _ in rollout(world, 200):
        assert obs[GYRO_Z] == pytest.approx(world.data.qvel[2], abs=1e-12)
        rates.append(obs[GYRO_Z])
    assert np.ptp(rates) > 1.0  # the robot really turned both ways


def test_compass_is_a_unit_vector_pointing_at_the_goal():
    world = World()
    for _, _, obs, _, info in rollout(world, 300):
        qpos = world.data.qpos
        to_goal = to_robot_frame(world.goal - qpos[:2], qpos[2])
        assert np.linalg.norm(obs[COMPASS]) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(obs[COMPASS], to_goal / np.linalg.norm(to_goal), atol=1e-12)
        assert info["distance"] == pytest.approx(np.linalg.norm(world.goal - qpos[:2]), abs=1e-12)


def test_velocimeter_and_magnetometer_are_in_the_robot_frame():
    world = World()
    field = world.model.opt.magnetic[:2]
    for _, _, obs, _, _ in rollout(world, 100):
        yaw = world.data.qpos[2]
        velocity = to_robot_frame(world.data.qvel[:2], yaw)
        np.testing.assert_allclose(obs[VELOCIMETER], velocity, atol=1e-12)
        np.testing.assert_allclose(obs[MAGNETOMETER], to_robot_frame(field, yaw), atol=1e-12)


@settings(max_examples=20, deadline=None)
@given(offset=st.floats(-360.0, 360.0), seed=st.integers(0, 2**31))
def test_compass_offset_rotates_the_reading_by_exactly_that_angle(offset, seed):
    world = World({"compass_offset_deg": offset})
    for _, _, obs, _, _ in rollout(world, 30, seed):
        qpos = world.data.qpos
        true = to_robot_frame(world.goal - qpos[:2], qpos[2])
        assert np.linalg.norm(obs[COMPASS]) == pytest.approx(1.0, abs=1e-12)
        error = wrapped(angle(obs[COMPASS]) - angle(true) - math.radians(offset))
        assert error == pytest.approx(0.0, abs=1e-9)
    assert world.compass_offset_deg == offset


def test_compass_fault_switches_on_between_steps():
    world = World()
    obs = world.reset(seed=3)
    world.compass_offset_deg = 20.0
    reading = world.sensor_readings()["compass"]
    rotation = wrapped(angle(reading) - angle(obs[COMPASS]))
    assert rotation == pytest.approx(math.radians(20.0), abs=1e-12)
    obs, _, _ = world.step([0.0, 0.0])
    qpos = world.data.qpos
    true = to_robot_frame(world.goal - qpos[:2], qpos[2])
    rotation = wrapped(angle(obs[COMPASS]) - angle(true))
    assert rotation == pytest.approx(math.radians(20.0), abs=1e-12)


def test_observation_from_sensors_rebuilds_the_world_observation_bit_for_bit():
    world = World({"compass_offset_deg": 20.0})
    for _, _, obs, _, _ in rollout(world, 100):
        assert observation_from_sensors(world.sensor_readings()).tobytes() == obs.tobytes()


def test_observation_order_follows_the_thesis():
    readings = {
        "accelerometer": [1.0, 2.0, 3.0],
        "velocimeter": [4.0, 5.0, 6.0],
        "gyro": [7.0, 8.0, 9.0],
        "magnetometer": [10.0, 11.0, 12.0],
        "compass": [13.0, 14.0],
        "time": 0.0,
    }
    observation = observation_from_sensors(readings)
    np.testing.assert_array_equal(observation, [1, 2, 13, 14, 9, 10, 11, 4, 5])
    assert World.observation_names == OBSERVATION_NAMES and len(OBSERVATION_NAMES) == 9


@pytest.mark.parametrize(
    "change, message",
    [
        ({"gyro": None}, "lack 'gyro'"),
        ({"compass": [1.0, 0.0, 0.0]}, "compass must have shape"),
        ({"accelerometer": [0.0, math.nan, 9.81]}, "finite"),
        ({"velocimeter": ["fast", 0.0, 0.0]}, "numeric"),
    ],
)
def test_observation_from_sensors_rejects_bad_readings(change, message):
    readings = _valid_readings()
    for key, value in change.items():
        if value is None:
            del readings[key]
        else:
            readings[key] = value
    with pytest.raises(ValueError, match=message):
        observation_from_sensors(readings)


def _valid_readings():
    world = World()
    world.reset()
    return world.sensor_readings()


def test_sensor_readings_are_copies_with_sim_time():
    world = World()
    world.reset()
    world.step([1.0, 1.0])
    readings = world.sensor_readings()
    assert readings["time"] == pytest.approx(world.config.frame_skip * world.model.opt.timestep)
    assert readings["accelerometer"][2] == pytest.approx(9.81)
    readings["gyro"][:] = 99.0
    assert world.sensor_readings()["gyro"][2] != 99.0


def test_turn_actuator_holds_a_steady_rate_without_chatter():
    world = World()
    world.reset(seed=0)
    rates = [world.step([0.0, 0.5])[0][GYRO_Z] for _ in range(100)]
    model, turn = world.model, world.model.actuator("turn")
    gear, kv = turn.gear[0], model.actuator_gainprm[turn.id, 0]
    damping = model.dof_damping[2]
    steady = gear * kv * 0.5 / (gear * gear * kv + damping)  # servo torque = joint damping
    assert np.ptp(rates[50:]) < 1e-4
    assert np.mean(rates[50:]) == pytest.approx(steady, rel=1e-3)


# -- reward and goals ---------------------------------------------------------
def test_reward_is_the_decrease_in_planar_distance():
    world = World()
    reached = 0
    for previous, _, _, reward, info in rollout(world, 300):
        qpos = world.data.qpos
        decrease = previous["distance"] - np.linalg.norm(previous["goal"] - qpos[:2])
        bonus = world.config.goal_bonus if info["goal_reached"] else 0.0
        reached += info["goal_reached"]
        assert reward == pytest.approx(decrease + bonus, abs=1e-12)
    assert reached > 0


def test_goal_respawns_with_bonus_when_reached():
    world = World()
    world.reset(seed=4)
    old_goal = world.goal
    before = np.linalg.norm(old_goal)  # the robot starts at the origin
    world.data.qpos[:2] = old_goal  # place the robot on the goal
    _, reward, info = world.step([0.0, 0.0])
    robot = world.data.qpos[:2]
    assert info["goal_reached"] and info["goals_reached"] == world.goals_reached == 1
    assert reward == pytest.approx(before - np.linalg.norm(old_goal - robot) + 1.0, abs=1e-12)
    new_goal = world.goal
    assert np.linalg.norm(new_goal - robot) >= world.config.goal_min_distance
    assert np.all(np.abs(new_goal) <= world.config.placement_extent)
    assert info["distance"] == pytest.approx(np.linalg.norm(new_goal - robot), abs=1e-12)
    assert np.array_equal(world.data.mocap_pos[0, :2], new_goal)
    # the next step pays for progress towards the new goal only
    _, reward, info = world.step([0.0, 0.0])
    assert not info["goal_reached"] and info["goals_reached"] == 1
    assert reward == pytest.approx(np.linalg.norm(new_goal - robot) - info["distance"], abs=1e-12)


def test_respawned_goals_keep_their_distance_from_the_robot():
    # min distance = extent: most of the square is excluded, so a placement
    # that ignored the robot would fail within a few respawns.
    world = World({"placement_extent": 1.0, "goal_min_distance": 1.0})
    world.reset(seed=0)
    for count in range(1, 21):
        world.data.qpos[:2] = world.goal
        _, _, info = world.step([0.0, 0.0])
        assert info["goals_reached"] == count
        assert np.linalg.norm(world.goal - world.data.qpos[:2]) >= 1.0
        assert np.all(np.abs(world.goal) <= 1.0)


def test_reset_places_robot_and_goal_as_configured():
    world = World()
    for seed in range(50):
        world.reset(seed=seed)
        qpos = world.data.qpos
        assert qpos[0] == qpos[1] == 0.0 and -math.pi <= qpos[2] <= math.pi
        assert np.linalg.norm(world.goal) >= 0.4 and np.all(np.abs(world.goal) <= 2.0)
        assert world.goals_reached == 0


# -- actions, config ------------------------------------------------------------
@pytest.mark.parametrize(
    "action",
    [[1.0], [1.0, 2.0, 3.0], [[1.0, 2.0]], 1.0, None, ["a", "b"],
     [math.nan, 0.0], [0.0, math.inf], [-math.inf, 0.0]],
)
def test_bad_actions_raise_and_change_nothing(action):
    world = World()
    world.reset(seed=1)
    world.step([0.5, 0.5])
    state = (world.data.time, world.data.qpos.copy(), world.data.qvel.copy())
    with pytest.raises(ValueError, match="action"):
        world.step(action)
    assert world.data.time == state[0]
    assert np.array_equal(world.data.qpos, state[1]) and np.array_equal(world.data.qvel, state[2])


def test_out_of_range_actions_are_clipped_and_flagged():
    wild, tame = World(), World()
    wild.reset(seed=2), tame.reset(seed=2)
    for _ in range(20):
        obs_w, _, info_w = wild.step(np.array([5.0, -3.0]))
        obs_t, _, info_t = tame.step((1.0, -1.0))
        assert info_w["clipped"] and not info_t["clipped"]
        assert np.array_equal(wild.data.ctrl, [1.0, -1.0])  # the command as applied
        assert obs_w.tobytes() == obs_t.tobytes()


def test_step_before_reset_is_an_error():
    with pytest.raises(RuntimeError, match="reset"):
        World().step([0.0, 0.0])


def test_config_from_dict_and_errors():
    assert World({"goal_radius": 0.25}).config == WorldConfig(goal_radius=0.25)
    with pytest.raises(ValueError, match="unknown WorldConfig keys: \\['episode_steps'\\]"):
        World({"episode_steps": 200})
    bad_values = [
        {"frame_skip": 0}, {"frame_skip": 2.5}, {"goal_radius": -1.0}, {"goal_bonus": math.nan},
        {"goal_min_distance": 0.2}, {"goal_min_distance": 3.0}, {"compass_offset_deg": math.inf},
    ]
    for bad in bad_values:
        with pytest.raises(ValueError):
            WorldConfig(**bad)
    with pytest.raises(ValueError, match="finite"):
        World().compass_offset_deg = math.nan


def test_frame_skip_sets_the_control_period():
    world = World({"frame_skip": 3})
    world.reset()
    world.step([0.0, 0.0])
    assert world.data.time == pytest.approx(3 * 0.002)


def test_goal_visual_matches_the_configured_radius():
    world = World({"goal_radius": 0.2})
    assert world.model.geom("goal").size[0] == 0.2


# -- goal seeking yardstick -------------------------------------------------------
def test_goal_seeking_theta_only_steers_by_the_compass():
    theta = goal_seeking_theta(turn_gain=3.0, forward_gain=2.0)
    expected = np.zeros((2, 9))
    expected[0, OBSERVATION_NAMES.index("compass_cos")] = 2.0
    expected[1, OBSERVATION_NAMES.index("compass_sin")] = 3.0
    np.testing.assert_array_equal(theta, expected)


def test_goal_seeking_return_matches_the_documented_sweep():
    assert mean_return(goal_seeking_theta()) == pytest.approx(4.4654, abs=1e-3)
    short = {"seeds": range(3), "steps": 50}
    assert mean_return(goal_seeking_theta(), **short) > mean_return(np.zeros((2, 9)), **short)
