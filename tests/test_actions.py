"""ActionTokenizer: vocabulary sizes, VPT conflict rules, mu-law bins, round trips, batch == single."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from prismatic_cab.actions import ENV_BUTTON_KEYS, ActionTokenizer

TOK = ActionTokenizer()


def action(**pressed):
    a = {k: 0 for k in ENV_BUTTON_KEYS}
    camera = pressed.pop("camera", (0.0, 0.0))
    a.update(pressed)
    a["camera"] = np.asarray(camera, dtype=float)
    return a


def test_vocabulary_sizes_and_null_ids():
    assert TOK.num_buttons == 4321
    assert TOK.num_mouse == 441
    assert TOK.null_mouse_id == 220
    assert TOK.encode(action()) == (0, 220)
    assert len(ENV_BUTTON_KEYS) == 20


def test_bin_centres_match_the_paper_bins():
    expected = [0, 0.178, 0.419, 0.746, 1.19, 1.791, 2.607, 3.712, 5.211, 7.244, 10]
    centres = TOK.camera.undiscretize(np.arange(10, 21))
    np.testing.assert_allclose(centres, expected, atol=2e-3)
    np.testing.assert_allclose(TOK.camera.undiscretize(np.arange(0, 11)), -np.array(expected[::-1]), atol=2e-3)


def test_joint_mouse_index_is_pitch_major():
    pitch_bin, yaw_bin = TOK.camera.discretize(np.array([3.712, -0.746]))
    assert (pitch_bin, yaw_bin) == (17, 7)
    _, mouse = TOK.encode(action(camera=(3.712, -0.746)))
    assert mouse == 17 * 21 + 7


def test_every_mouse_id_round_trips_through_its_bin_centre():
    ids = np.arange(441)
    camera = TOK.camera.decode(ids)
    np.testing.assert_array_equal(TOK.camera.encode(camera), ids)


def test_camera_is_clipped_to_maxval():
    _, mouse = TOK.encode(action(camera=(90.0, -45.0)))
    assert mouse == 20 * 21 + 0


def test_every_button_id_round_trips():
    ids = np.arange(TOK.num_buttons)
    keys, _ = TOK.decode_batch(ids, np.full_like(ids, 220))
    np.testing.assert_array_equal(TOK.buttons.encode(keys), ids)
    assert len({tuple(k) for k in keys}) == TOK.num_buttons


@pytest.mark.parametrize("pressed, expected", [
    ({"forward": 1, "back": 1}, {}),
    ({"left": 1, "right": 1, "jump": 1}, {"jump": 1}),
    ({"sprint": 1, "sneak": 1}, {"sneak": 1}),
    ({"hotbar.1": 1, "hotbar.3": 1}, {"hotbar.3": 1}),
    ({"forward": 1, "attack": 1, "use": 1, "drop": 1}, {"forward": 1, "attack": 1, "use": 1, "drop": 1}),
])
def test_conflicting_buttons_follow_vpt(pressed, expected):
    button, _ = TOK.encode(action(**pressed))
    decoded = TOK.decode(button, 220)
    assert {k: v for k, v in decoded.items() if k != "camera" and v} == expected


def test_inventory_is_exclusive_and_nulls_the_camera():
    button, mouse = TOK.encode(action(inventory=1, forward=1, attack=1, camera=(5.0, 5.0)))
    assert button == 4320 and mouse == 220
    decoded = TOK.decode(button, 300)
    assert decoded["inventory"] == 1 and sum(decoded[k] for k in ENV_BUTTON_KEYS) == 1
    np.testing.assert_array_equal(decoded["camera"], [0.0, 0.0])


def test_button_index_is_the_product_of_groups_in_order():
    # hotbar.2 (2) * 432 + forward (1) * 144 + right (2) * 48 + sprint (1) * 16 + use 8 + drop 0 + attack 2 + jump 1
    button, _ = TOK.encode(action(**{"hotbar.2": 1, "forward": 1, "right": 1, "sprint": 1, "use": 1,
                                     "attack": 1, "jump": 1}))
    assert button == 2 * 432 + 1 * 144 + 2 * 48 + 1 * 16 + 8 + 2 + 1


def test_batch_api_equals_single_api():
    rng = np.random.default_rng(0)
    keys = rng.integers(0, 2, (300, 20)) * (rng.random((300, 20)) < 0.2)
    camera = rng.normal(0, 6, (300, 2))
    buttons, mice = TOK.encode_batch(keys, camera)
    for i in range(0, 300, 7):
        a = {k: int(v) for k, v in zip(ENV_BUTTON_KEYS, keys[i])}
        a["camera"] = camera[i]
        assert TOK.encode(a) == (buttons[i], mice[i])


def test_config_bin_parameters_are_honoured():
    vpt = ActionTokenizer(camera_binsize=2, camera_maxval=10, camera_mu=10)
    assert vpt.num_mouse == 121 and vpt.null_mouse_id == 60
    np.testing.assert_array_equal(vpt.camera.encode(vpt.camera.decode(np.arange(121))), np.arange(121))
    with pytest.raises(ValueError, match="integer"):
        ActionTokenizer(camera_binsize=3, camera_maxval=10)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="unknown action keys"):
        TOK.encode({"fly": 1})
    with pytest.raises(ValueError, match="button id"):
        TOK.decode(4321, 0)
    with pytest.raises(ValueError, match="mouse id"):
        TOK.decode(0, 441)


def test_all_group_combinations_are_distinct_ids():
    groups = [range(10), range(3), range(3), range(3), range(2), range(2), range(2), range(2)]
    assert sum(1 for _ in itertools.product(*groups)) + 1 == TOK.num_buttons
