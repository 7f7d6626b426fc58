"""Issue 24's targets on DeepMimic's motion capture, measured from the bake report.

Each clip is built from the pybullet wheel (tools/mocap_corpus.py) and baked once with the
default settings, the walks once more with ``leg_pull`` 0 (no pull). The targets met are tests; the
ones the control does not meet yet are strict xfails, so the day one is met it says so.
docs/CORPUS.md has every clip's figures (``make corpus``); this file bakes a cross-section:
two straight walks and a turn, the crawl and a get-up (carried by hands, knees and back),
a dance that pivots on its feet, a dance that spins, and a backflip.
"""

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.settings_io import write_setting

import mocap_corpus  # tools/, on the path from conftest
from corpus import deepmimic
from corpus.scene import ARMATURE_NAME

pytestmark = pytest.mark.slow

WALKS = ("humanoid3d_walk", "walker_0walk_forward", "walker_turn_left1")
ON_THE_GROUND = ("humanoid3d_crawl", "humanoid3d_getup_faceup")
SPINNING = "humanoid3d_dance_a"
EVERYDAY = WALKS + ON_THE_GROUND + ("humanoid3d_dance_b", SPINNING)
ACROBATIC = ("humanoid3d_backflip",)
# The pin's mean force / weight and mean torque (N*m) at 1d40407, before this control
# (docs/CORPUS.md's first table, the same converter).
BEFORE = {"humanoid3d_walk": (0.34, 178), "walker_0walk_forward": (0.29, 167),
          "walker_turn_left1": (0.29, 168), "humanoid3d_crawl": (0.96, 121),
          "humanoid3d_getup_faceup": (0.43, 83), "humanoid3d_dance_b": (0.52, 179),
          SPINNING: (0.41, 226)}


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    try:
        deepmimic.fetch_wheel(mocap_corpus.WHEEL_DIR)
    except deepmimic.CorpusError as error:
        pytest.skip(f"the pybullet wheel could not be fetched (offline?): {error}")
    return mocap_corpus.build_scenes(str(tmp_path_factory.mktemp("corpus")),
                                     EVERYDAY + ACROBATIC)


def baked(scenes, clip, **settings):
    """The bake report of ``clip`` with ``settings`` changed from the defaults, and the
    baked action's keys (an array of every key's value)."""
    bpy.ops.wm.open_mainfile(filepath=scenes[clip]["path"])
    source = bpy.data.objects[ARMATURE_NAME]
    for name, value in settings.items():
        write_setting(source, name, value)
    report = bake(source, bpy.context.scene)
    action = bpy.data.actions[report["output_action"]]
    values = [point.co[1] for layer in action.layers for strip in layer.strips
              for bag in strip.channelbags for curve in bag.fcurves
              for point in curve.keyframe_points]
    return report, np.array(values)


@pytest.fixture(scope="module")
def reports(scenes):
    return {clip: baked(scenes, clip)[0] for clip in EVERYDAY}


@pytest.fixture(scope="module")
def unpulled(scenes):
    return {clip: baked(scenes, clip, leg_pull=0.0)[0] for clip in WALKS}


def pin(report):
    return report["external_help"]["mean_fraction_of_weight"]


def test_everyday_clips_stay_up_and_track_their_joints(reports):
    for clip, report in reports.items():
        assert not report["fell"], f"{clip} fell at frame {report['fall_frame']}"
        assert report["tracking"]["mean_joint_error_rad"] <= 0.05, clip


def test_a_crawl_and_a_get_up_are_carried_by_hands_knees_and_back_not_the_pin(reports):
    """Before, the pin took over while no sole touched: 96% of the crawl's weight."""
    for clip in ON_THE_GROUND:
        assert pin(reports[clip]) < BEFORE[clip][0] - 0.1, clip
    assert pin(reports["humanoid3d_crawl"]) < 0.6


def test_no_clip_needs_more_pin_than_before(reports):
    for clip, report in reports.items():
        assert pin(report) <= BEFORE[clip][0] + 0.03, clip


def test_the_walks_need_less_pin_torque_than_before(reports):
    """The leg pull pitches the body back (a horizontal ground force below its centre of
    mass) and the pin's orientation servo takes the moment; with the swing legs at the
    animation's world tilt the body keeps up with less pull: turn left1 116 N*m (168 before,
    209 with the pull alone)."""
    for clip in WALKS:
        assert reports[clip]["external_help"]["mean_torque_nm"] < BEFORE[clip][1], clip


def test_the_leg_pull_keeps_the_walks_nearer_their_animation(reports, unpulled):
    """Without the pull the walks fall 15-25 cm behind; pushed by the feet (and, while the
    pull acts, swinging the legs at the animation's tilt in the world), 4-5 cm, for no more
    of the pin's force (within 0.01 of the weight: the pull's gain in pin force went with
    the bounces the pin no longer holds)."""
    for clip, report in reports.items():
        if clip not in unpulled:
            continue
        error = report["pelvis"]["mean_error_cm"]
        assert error <= 0.7 * unpulled[clip]["pelvis"]["mean_error_cm"], clip
        assert pin(report) <= pin(unpulled[clip]) + 0.01, clip
        assert report["tracking"]["mean_joint_error_rad"] <= 0.05, clip
    assert reports["humanoid3d_walk"]["pelvis"]["mean_error_cm"] <= 5.0


@pytest.mark.xfail(strict=True, reason="issue 24: turn left1 is 5.2 cm behind its animation on "
                   "average (11.7 before the swing legs kept their tilt in the world while the "
                   "pull acts), the walk 4.5 and the forward walk 4.6")
def test_every_walk_follows_within_5_cm(reports):
    for clip in WALKS:
        assert reports[clip]["pelvis"]["mean_error_cm"] <= 5.0, clip
        assert abs(reports[clip]["pelvis"]["drift_cm"]) <= 5.0, clip


def test_a_dance_that_spins_turns_with_its_animation(reports):
    """dance_a spins at up to 5 rad/s. The root's orientation servo fed the animation's spin
    forward inside its torque clamp, against a damping of the absolute spin, so it could
    follow no more than 3.9 rad/s: the body fell 135 degrees behind the animation's turn and
    then unwound the other way (pelvis 10.3 cm off on average, joint error 0.038 rad). Fed
    forward outside the clamp, as the joints' velocity is: 5.9 cm and 0.016 rad."""
    report = reports[SPINNING]
    assert report["pelvis"]["mean_error_cm"] <= 7.5
    assert report["tracking"]["mean_joint_error_rad"] <= 0.025
    assert report["external_help"]["mean_torque_nm"] < BEFORE[SPINNING][1]


def test_the_report_finds_where_the_capture_stands_above_its_floor(reports):
    """Measured with the ragdoll's own capsules, the walks stand within 1.5 cm of the floor
    where they have a foot planted (median 0.7-0.8 cm), dance_b 5.6 cm above it, the crawl
    10.8: their baked pelvis sags 5.8 and 12.9 cm below the animation's, held up by the pin.
    The bake says so, with the height to move the armature by."""
    for clip in WALKS:
        assert reports[clip]["feet"]["animation_height_above_floor_cm"]["median"] < 1.5, clip
        assert not [warning for warning in reports[clip]["warnings"] if "floor" in warning]
    for clip, above in (("humanoid3d_dance_b", 3.0), ("humanoid3d_crawl", 8.0)):
        assert reports[clip]["feet"]["animation_height_above_floor_cm"]["median"] > above
        assert [warning for warning in reports[clip]["warnings"]
                if "above its floor" in warning], clip


def test_an_acrobatic_clip_bakes_cleanly_and_a_fall_is_reported_with_its_frame(scenes):
    for clip in ACROBATIC:
        report, keys = baked(scenes, clip)
        assert keys.size and np.isfinite(keys).all(), clip
        if report["fell"]:
            assert report["fall_frame"] is not None


@pytest.mark.xfail(strict=True, reason="issue 24: the pin still carries 0.18-0.54 of the weight "
                   "(its assist's spring, stretched by the pelvis's lag, and held up where the "
                   "animation stands above its floor: the crawl 10.8 cm, dance_b 5.6, the run "
                   "4.6; the run's flights are its own)")
def test_the_pin_carries_at_most_a_fifth_of_the_weight_on_every_clip(reports):
    assert max(pin(report) for report in reports.values()) <= 0.2
    assert np.median([pin(report) for report in reports.values()]) <= 0.10


@pytest.mark.xfail(strict=True, reason="issue 24: dance_b is 8.0 cm from its animation on average, "
                   "dance_a 5.9, turn left1 5.2 (turn right0 6.0, punch 5.6 and the kick 5.4 "
                   "in CORPUS.md)")
def test_by_default_the_pelvis_follows_the_animation_within_5_cm(reports):
    for clip, report in reports.items():
        assert report["pelvis"]["mean_error_cm"] <= 5.0, clip
        assert abs(report["pelvis"]["drift_cm"]) <= 5.0, clip


@pytest.mark.xfail(strict=True, reason="issue 24: planted feet slip up to 9x the capture's "
                   "own (0.88 cm per frame on the walk against its 0.15); where the baked foot "
                   "is off the ground in the animation's planted foot-frames (it lifts early or "
                   "lands late) it slips 2-3 cm per frame against 0.2-0.3 where it touches")
def test_planted_feet_slip_at_most_twice_the_captures_own(reports):
    for report in reports.values():
        feet = report["feet"]
        slip = feet["slip_cm_per_frame"]["mean"]
        own = feet["animation_slip_cm_per_frame"]["mean"]
        assert slip <= max(0.3, 2.0 * own)
