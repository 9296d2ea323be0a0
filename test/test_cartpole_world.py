"""The MuJoCo cart-pole world: physics against the benchmark, the fault, starts, pushes, reward, determinism."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_bridge.cartpole_world import (JOINT_NAMES, NEWTONS_PER_COMMAND, OBSERVATION_NAMES, CartPoleConfig,
                                       CartPoleWorld, balance_reward)

QUIET = {"push_period": 0}  # no pushes: the physics alone


def trajectory_bytes(world, seed, steps=300):
    rng = np.random.default_rng(seed)
    obs = world.reset(seed=seed)
    chunks = [obs.tobytes()]
    for _ in range(steps):
        obs, reward, _ = world.step([rng.uniform(-1.2, 1.2)])
        chunks += [obs.tobytes(), np.float64(reward).tobytes()]
    return b"".join(chunks)


def test_same_seed_gives_bit_identical_trajectories_and_other_seeds_differ():
    assert trajectory_bytes(CartPoleWorld(seed=3), 3) == trajectory_bytes(CartPoleWorld(seed=99), 3)
    assert trajectory_bytes(CartPoleWorld(), 3) != trajectory_bytes(CartPoleWorld(), 4)


def test_observation_is_the_joint_state_in_order():
    world = CartPoleWorld(seed=1)
    world.reset()
    for _ in range(5):
        obs, _, _ = world.step([0.3])
    state = world.joint_state()
    assert state["name"] == list(JOINT_NAMES) == ["cart", "pole"]
    np.testing.assert_array_equal(obs, [state["position"][0], state["velocity"][0], state["position"][1],
                                        state["velocity"][1]])
    assert OBSERVATION_NAMES == ("cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity")
    assert state["time"] == pytest.approx(5 * 0.02)


def test_a_pole_leaning_towards_plus_x_falls_that_way_and_a_push_to_plus_x_catches_it():
    # Sign conventions the factory gain depends on: angle > 0 leans to +x; a force to +x rotates it back.
    free, pushed = CartPoleWorld(QUIET), CartPoleWorld(QUIET)
    for world in (free, pushed):
        world.set_state([0.0, 0.0, 0.05, 0.0])
    for _ in range(5):
        leaning, _, _ = free.step([0.0])
        caught, _, _ = pushed.step([1.0])
    assert leaning[2] > 0.05 and leaning[3] > 0
    assert caught[3] < 0 and caught[1] > 0


def test_cart_acceleration_from_rest_matches_the_benchmark_equations():
    # Barto et al.'s cart-pole (the constants of the MJCF): at φ = 0, φ̇ = 0 with force F,
    # ẍ = F / (M + m − 3m/4 ... ) for a uniform rod: ẍ = (4F/3) / ((4/3)(M + m) − m) and φ̈ = −3ẍ / (2L)·…;
    # compare the first 2 ms step's velocity change with the closed form for a rod of length L = 1 m.
    world = CartPoleWorld({**QUIET, "frame_skip": 1})
    world.set_state([0.0, 0.0, 0.0, 0.0])
    obs, _, _ = world.step([1.0])
    force, cart, pole, half = NEWTONS_PER_COMMAND, 1.0, 0.1, 0.5
    # Lagrange for a rod of inertia m(2l)²/3 about the hinge: (M + m) ẍ + m l φ̈ = F, m l ẍ + (4/3) m l² φ̈ = 0
    # (at φ = 0, from rest): ẍ = F / (M + m − 3m/4), φ̈ = −3 ẍ / (4 l).
    x_acc = force / (cart + pole - 0.75 * pole)
    phi_acc = -3 * x_acc / (4 * half)
    assert obs[1] / 0.002 == pytest.approx(x_acc, rel=0.02)  # the capsule's round ends add a little inertia
    assert obs[3] / 0.002 == pytest.approx(phi_acc, rel=0.02)


@pytest.mark.parametrize("efficiency", [0.6, 0.25])
def test_the_fault_delivers_its_share_of_the_command(efficiency):
    # A faulty motor under command c moves the robot exactly as a healthy one under efficiency × c.
    faulty, healthy = CartPoleWorld({**QUIET, "motor_efficiency": efficiency}), CartPoleWorld(QUIET)
    for world in (faulty, healthy):
        world.set_state([0.1, -0.2, 0.05, 0.3])
    for command in (0.8, -0.5, 1.0, 0.2):
        a, _, info = faulty.step([command])
        b, _, _ = healthy.step([efficiency * command])
        np.testing.assert_array_equal(a, b)
        assert info["force"] == pytest.approx(efficiency * command * NEWTONS_PER_COMMAND)


def test_commands_are_clipped_before_the_efficiency():
    world, reference = CartPoleWorld({**QUIET, "motor_efficiency": 0.6}), CartPoleWorld({**QUIET, "motor_efficiency": 0.6})
    world.reset(seed=0)
    reference.reset(seed=0)
    obs, _, info = world.step([3.0])
    expected, _, _ = reference.step([1.0])
    np.testing.assert_array_equal(obs, expected)
    assert info["clipped"] and info["force"] == pytest.approx(6.0)


def test_a_scheduled_fault_appears_at_its_step():
    world = CartPoleWorld({**QUIET, "motor_efficiency": 0.6, "fault_from_step": 3})
    world.reset(seed=0)
    forces = [world.step([1.0])[2]["force"] for _ in range(5)]
    assert forces == pytest.approx([10.0, 10.0, 10.0, 6.0, 6.0])
    assert world.motor_efficiency == 0.6


def test_starts_are_uniform_within_their_spreads():
    config = CartPoleConfig()
    world = CartPoleWorld(config, seed=5)
    starts = np.array([world.reset() for _ in range(400)])
    spread = np.array([config.start_position, config.start_velocity, config.start_angle,
                       config.start_angular_velocity])
    assert np.all(np.abs(starts) <= spread)
    assert np.all(np.abs(starts).max(axis=0) > 0.9 * spread)  # they reach out to the bounds


def test_pushes_come_every_push_period_steps_since_the_reset_and_change_the_pole_speed():
    config = {"push_period": 7, "push_speed": 1.5}
    world, quiet = CartPoleWorld(config, seed=2), CartPoleWorld(QUIET, seed=2)
    for w in (world, quiet):
        w.reset()
    pushed_at = []
    for step in range(1, 30):
        obs, _, info = world.step([0.0])
        calm, _, _ = quiet.step([0.0])
        if info["pushed"]:
            pushed_at.append(step)
            assert abs(info["pushed"]) <= 1.5
            assert obs[3] - calm[3] == pytest.approx(info["pushed"], abs=1e-12)
            quiet.set_state(obs)  # go on from the pushed state
            quiet._steps_since_reset = world._steps_since_reset
    assert pushed_at == [7, 14, 21, 28]
    world.reset()
    assert [step for step in range(1, 8) if world.step([0.0])[2]["pushed"]] == [7]  # counted from the reset


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=4, max_size=4), st.floats(0.1, 3), st.floats(0.05, 1))
def test_reward_is_minus_the_saturated_quadratic(state, position_scale, angle_scale):
    reward = balance_reward(np.array([state]), position_scale, angle_scale)[0]
    q = (state[0] / position_scale) ** 2 + (state[2] / angle_scale) ** 2
    assert reward == pytest.approx(-min(1.0, q))
    assert -1.0 <= reward <= 0.0


def test_the_step_reward_is_that_of_the_state_reached():
    world = CartPoleWorld(seed=4)
    world.reset()
    for command in (0.5, -1.0, 0.0):
        obs, reward, _ = world.step([command])
        assert reward == balance_reward(obs[None], 1.0, 0.2)[0]


def test_control_period_is_frame_skip_physics_steps():
    assert CartPoleConfig().control_period_ns == 20_000_000
    assert CartPoleConfig(frame_skip=5).control_period_ns == 10_000_000


@pytest.mark.parametrize("change, message", [
    ({"motor_efficiency": 1.5}, "motor_efficiency"), ({"frame_skip": 0}, "frame_skip"),
    ({"push_period": -1}, "push_period"), ({"angle_scale": 0.0}, "scale"), ({"start_angle": math.nan}, "finite"),
    ({"start_angle": -0.1}, "start_angle"), ({"fault_from_step": 1.5}, "fault_from_step"),
    ({"compass_offset_deg": 20.0}, "unknown CartPoleConfig keys"),
])
def test_bad_constants_are_refused_with_their_name(change, message):
    with pytest.raises(ValueError, match=message):
        CartPoleConfig.from_dict(change)


@pytest.mark.parametrize("action", [[0.1, 0.2], [math.nan], "push"])
def test_bad_actions_are_refused(action):
    world = CartPoleWorld()
    world.reset()
    with pytest.raises(ValueError, match="action"):
        world.step(action)


def test_step_before_reset_is_an_error():
    with pytest.raises(RuntimeError, match="reset"):
        CartPoleWorld().step([0.0])


def test_a_falling_pole_is_caught_counted_and_stood_up_at_a_new_start():
    world = CartPoleWorld({**QUIET, "fall_angle": 0.5}, seed=8)
    world.set_state([0.0, 0.0, 0.45, 4.0])  # falling fast to +x: past 0.5 within the step
    obs, reward, info = world.step([0.0])
    assert info["fell"] and world.falls == 1 and reward == -1.0
    start = CartPoleWorld({**QUIET, "fall_angle": 0.5}, seed=8).reset()  # the generator's first draw
    np.testing.assert_array_equal(obs, start)
    obs, _, info = world.step([0.0])
    assert not info["fell"] and world.falls == 1
