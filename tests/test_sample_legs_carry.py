"""The samples carried by their own legs, measured as an animator would see them.

Each figure is checked against the old control in the same test (assist 1: the root pin
carries the body), so copying the animation or keeping the pin could not pass. The foot
figures come from the simulated feet over every frame in which the animation has a foot
planted, and are checked against the baked physics rig's own bones.
"""

import os

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from conftest import REPO

SAMPLES = os.path.join(REPO, "sample_scenes")


def bake_sample(name, **settings):
    """The report of a bake of sample ``name`` to the physics rig, with ``settings`` set on
    the armature (``load_mass_kg`` on its load, ``load_posture`` as its ``posture``)."""
    bpy.ops.wm.open_mainfile(filepath=os.path.join(SAMPLES, f"{name}.blend"))
    source = bpy.data.objects["Humanoid"]
    source.active_ragdoll.bake_to = "PHYSICS"
    for key, value in settings.items():
        owner = source.active_ragdoll.load if key.startswith("load_") else source.active_ragdoll
        setattr(owner, key.removeprefix("load_") if key == "load_posture" else key, value)
    return bake(source, bpy.context.scene)


def test_the_walk_is_carried_by_its_legs_where_the_pin_carried_half():
    """The ground carries 0.87 of the weight over the planted frames (0.92 without the leg
    pull), the pin 0.096 either way: both are sampled at the frames' ends, and the rest is
    the body's vertical acceleration at those instants."""
    new, old = bake_sample("walk"), bake_sample("walk", assist=1.0)
    assert not new["fell"]
    assert new["tracking"]["mean_joint_error_rad"] <= 0.03
    assert new["external_help"]["ground_share_planted"] >= 0.85
    assert new["external_help"]["mean_fraction_of_weight"] <= 0.10
    assert old["external_help"]["ground_share_planted"] < 0.5
    assert old["external_help"]["mean_fraction_of_weight"] > 0.5
    feet = new["feet"]
    assert feet["net_slide_cm_max"] <= 3.0
    assert feet["floating_share"] <= 0.05
    assert feet["frames_without_contact"] == 0


def test_the_walks_planted_feet_slip_less_than_3_mm_per_frame():
    """0.17 cm per frame. With the leg joints at their full gains (assist 1 keeps them) the
    joints were locked to the animation's velocity, and each change of it at a frame's start
    kicked the stance foot forward off the ground: 0.35."""
    assert bake_sample("walk")["feet"]["slip_cm_per_frame"]["mean"] <= 0.3


def test_the_foot_figures_are_the_physics_rigs_own_bones():
    report = bake_sample("walk")
    rig = bpy.data.objects[report["physics_rig"]]
    scene, feet = bpy.context.scene, report["feet"]
    planted = np.array(feet["per_frame_planted"])
    ankles = []
    for frame in range(report["frame_start"], report["frame_end"] + 1):
        scene.frame_set(frame)
        ankles.append([np.array(rig.matrix_world @ rig.pose.bones[name].head)
                       for name in feet["feet"]])
    ankles = np.array(ankles)
    step = np.linalg.norm(np.diff(ankles[..., :2], axis=0), axis=-1) * 100.0
    slips = step[planted[1:] & planted[:-1]]
    assert len(slips) > 50
    assert slips.mean() == pytest.approx(feet["ankle_slip_cm_per_frame"]["mean"], abs=1e-3)
    assert slips.max() == pytest.approx(feet["ankle_slip_cm_per_frame"]["max"], abs=1e-3)


@pytest.mark.slow
def test_a_30_kg_carry_loads_the_legs_and_keeps_the_box():
    light, heavy = (bake_sample("lift_carry", load_mass_kg=mass) for mass in (15.0, 30.0))
    old = bake_sample("lift_carry", load_mass_kg=30.0, assist=1.0)
    for report in (light, heavy):
        assert not report["fell"] and not report["load"]["dropped"]
        assert report["external_help"]["ground_share_planted"] >= 0.9
        assert report["external_help"]["mean_fraction_of_weight"] <= 0.10
        assert report["load"]["carry"]["max_hand_gap_m"] <= 0.02
    assert old["external_help"]["ground_share_planted"] < 0.6
    shifts = [report["load"]["carry"]["mean_pelvis_shift_m"] for report in (light, heavy)]
    assert shifts[1] < shifts[0] < 0.0, "the hips go back, more for more mass"
    assert heavy["load"]["com_in_support_fraction"] >= 0.95


@pytest.mark.slow
def test_a_carry_bends_the_knees_holds_the_box_level_and_plants_the_feet():
    """The levelling grip (physics.load.grip) keeps the box within 8 degrees of level at 15 and
    30 kg; without it the box tilted 9.0 and 13.7 degrees as the carrier stood up."""
    for mass in (15.0, 30.0):
        report = bake_sample("lift_carry", load_mass_kg=mass)
        carry = report["load"]["carry"]
        assert carry["max_tilt_rad"] <= np.radians(8.0), (mass, carry["max_tilt_rad"])
        assert carry["mean_extra_knee_flexion_rad"] > 0.05
        assert carry["max_hand_gap_m"] <= 0.02


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "planted feet are now found from heel strike to toe-off (physics/feet/planted_feet.py), not "
    "only where the foot's centre is still: over whole stances a simulated sole point slides "
    "beyond the animation's by 3.6 cm on the stairs, 3.3 and 4.8 cm in the 15 and 30 kg carry "
    "(the check held 3 cm at the ankle over the shorter still runs); issue #24 part 3"))
def test_a_planted_sole_point_slides_at_most_3_cm_over_a_stance_on_stairs_and_a_carry():
    reports = [bake_sample("stairs")] + [bake_sample("lift_carry", load_mass_kg=mass)
                                        for mass in (15.0, 30.0)]
    slides = [report["feet"]["net_slide_cm_max"] for report in reports]
    assert max(slides) <= 3.0, slides


@pytest.mark.slow
def test_the_knees_bend_more_for_more_mass_and_the_feet_stay_planted():
    """The default posture (whole_body_legs) makes the hips' shift on the targets (pelvis
    back and down, legs solved to the animated feet): the knees bend more, and the hips go
    back further, for more mass, while the combined centre of mass stays over the feet, the
    box in the hands and the feet where they were planted. Moving the pin's point instead
    (whole_body, the default before) bends no knee and lets the 30 kg feet slide 4 cm."""
    light, heavy = (bake_sample("lift_carry", load_mass_kg=mass) for mass in (15.0, 30.0))
    pin = bake_sample("lift_carry", load_mass_kg=30.0, load_posture="whole_body")
    for report in (light, heavy):
        assert report["load"]["posture"] == "whole_body_legs"
        assert not report["fell"] and not report["load"]["dropped"]
        assert report["load"]["com_in_support_fraction"] >= 0.95
        assert report["load"]["carry"]["max_hand_gap_m"] <= 0.02
    knees = [report["load"]["carry"]["mean_extra_knee_flexion_rad"] for report in (light, heavy)]
    shifts = [report["load"]["carry"]["mean_pelvis_shift_m"] for report in (light, heavy)]
    assert knees[1] > knees[0] > 0.05 > abs(pin["load"]["carry"]["mean_extra_knee_flexion_rad"])
    assert shifts[1] < shifts[0] < 0.0
    assert pin["feet"]["net_slide_cm_max"] > 3.0


@pytest.mark.slow
def test_the_carry_figures_are_what_the_baked_box_and_bones_show():
    """load.carry's tilt and knee flexion, measured again on the baked box object and the
    baked physics rig against the animated armature, over the carried frames (the last
    ``frames`` of the sample, which carries the box to its end)."""
    report = bake_sample("lift_carry", load_mass_kg=30.0)
    carry, scene = report["load"]["carry"], bpy.context.scene
    rig, source = bpy.data.objects[report["physics_rig"]], bpy.data.objects["Humanoid"]
    box = bpy.data.objects[f"{report['load']['object']}_physics"]

    def flexion(armature, side):
        hip, knee, ankle = (np.array(armature.matrix_world @ armature.pose.bones[name].head)
                            for name in (f"thigh.{side}", f"shin.{side}", f"foot.{side}"))
        thigh, shin = knee - hip, ankle - knee
        return np.arccos(thigh @ shin / np.linalg.norm(thigh) / np.linalg.norm(shin))

    tilts, knees = [], []
    for frame in range(report["frame_end"] - carry["frames"] + 1, report["frame_end"] + 1):
        scene.frame_set(frame)
        tilts.append(np.arccos(np.clip(box.matrix_world.to_3x3().normalized()[2][2], -1, 1)))
        knees += [flexion(rig, side) - flexion(source, side) for side in "LR"]
    assert max(tilts) == pytest.approx(carry["max_tilt_rad"], abs=0.02)
    assert np.mean(knees) == pytest.approx(carry["mean_extra_knee_flexion_rad"], abs=0.01)


@pytest.mark.slow
def test_stairs_and_terrain_put_their_weight_on_the_feet():
    """The ground carries most of the weight where the old pin carried more than half. (The
    terrain's foot figures are in the terrain test below.)"""
    for name, ground in (("stairs", 0.8), ("terrain", 0.75)):
        new, old = bake_sample(name), bake_sample(name, assist=1.0)
        assert not new["fell"]
        assert new["external_help"]["ground_share_planted"] >= ground, name
        assert old["external_help"]["ground_share_planted"] < 0.5, name


def baked_knee_flexion(report):
    """(F, 2) flexion of the baked physics rig's left and right knees, degrees: the angle
    between thigh (hip to knee) and shin (knee to ankle), from its bones frame by frame."""
    rig, scene = bpy.data.objects[report["physics_rig"]], bpy.context.scene
    flexion = []
    for frame in range(report["frame_start"], report["frame_end"] + 1):
        scene.frame_set(frame)
        row = []
        for side in "LR":
            hip, knee, ankle = (np.array(rig.matrix_world @ rig.pose.bones[f"{bone}.{side}"].head)
                                for bone in ("thigh", "shin", "foot"))
            thigh, shin = knee - hip, ankle - knee
            cosine = thigh @ shin / (np.linalg.norm(thigh) * np.linalg.norm(shin))
            row.append(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))
        flexion.append(row)
    return np.array(flexion)


@pytest.mark.slow
def test_the_stairs_are_climbed_on_the_treads_without_knee_snaps():
    """The feet stand on every tread they are planted on, and the knees do not snap.

    Before foot placement eased the body up each riser, the body was thrown 20 cm above its
    target at every step: the planted feet floated in 52% of the frames, no foot touched
    anything in 104, the knees turned by up to 61 degrees in a frame (27 times), and the pin
    gave 54% of the weight. With the leg joints at full gains no sole touched the landing in
    2 frames (the body bounced where the ground's force spiked at a frame's start) and the
    pin gave 10.4% of the weight.
    """
    report = bake_sample("stairs")
    steps = [o for o in bpy.data.objects if o.name.startswith("Step")]
    top = max(o.matrix_world.translation.z + o.dimensions.z / 2 for o in steps)
    assert not report["fell"]
    assert report["root_height_m"]["max"] > report["root_rest_height_m"] + 0.9 * top
    feet = report["feet"]
    assert feet["planted_foot_frames"] > 200, "the climb's planted frames are all counted"
    assert feet["floating_share"] <= 0.05
    assert feet["frames_without_contact"] == 0
    assert feet["slip_cm_per_frame"]["mean"] <= 0.3
    assert report["external_help"]["mean_fraction_of_weight"] <= 0.10
    snaps = np.abs(np.diff(baked_knee_flexion(report), axis=0))
    assert snaps.max() <= 20.0, f"a knee turned {snaps.max():.0f} degrees in one frame"


@pytest.mark.slow
def test_terrain_keeps_a_foot_on_the_ground_whenever_the_animation_does():
    """A planted foot floats more than 1 cm above the ground in 1.6% of its planted frames,
    no frame has both feet in the air where the animation has one planted, a stance foot
    slides 2.2 cm at most and slips 0.22 cm per frame. With the leg joints at full gains the
    body popped 1.5-4 cm off the ground after heel strikes (a foot landing on a leg locked to
    the animation's velocity bounced): 9.7%, 24 frames, 4.3 cm and 0.43."""
    feet = bake_sample("terrain")["feet"]
    assert feet["frames_without_contact"] == 0
    assert feet["floating_share"] <= 0.05
    assert feet["net_slide_cm_max"] <= 3.0
    assert feet["slip_cm_per_frame"]["mean"] <= 0.3
