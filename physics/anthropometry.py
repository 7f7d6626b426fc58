"""Default body data per humanoid segment role, with their sources.

Roles are the segment names of ``segments.ROLES``. Every table here is data, applied in one
place by ``layout.py``; change a number here, not in the code that uses it.
"""

# Segment mass as a percentage of total body mass.
# Source: P. de Leva, "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters",
# J. Biomechanics 29(9), 1996, Table 4 (male): head+neck 6.94, upper trunk 15.96, middle trunk
# 16.33, lower trunk 11.17, upper arm 2.71, forearm 1.62, hand 0.61, thigh 14.16, shank 4.33,
# foot 1.37 (sums to 100 with both sides).
# Our splits of de Leva's segments over rig bones: head+neck as head 5.74 / neck 1.20; the
# shoulder girdle (clavicle) takes 1.0 per side out of the upper trunk; the foot as foot 1.07 /
# toes 0.30.
MASS_PERCENT = {
    "pelvis": 11.17,
    "spine": 16.33,
    "chest": 13.96,
    "neck": 1.20,
    "head": 5.74,
    "clavicle": 1.00,
    "upper_arm": 2.71,
    "forearm": 1.62,
    "hand": 0.61,
    "thigh": 14.16,
    "shin": 4.33,
    "foot": 1.07,
    "toe": 0.30,
}

# Where a role's mass goes when the rig has no bone for it (e.g. a rig without a chest bone
# gives the upper trunk to its spine bones). Followed until a present role is found.
MASS_FALLBACK = {
    "chest": "spine",
    "spine": "chest",
    "pelvis": "spine",
    "neck": "head",
    "head": "neck",
    "clavicle": "chest",
    "hand": "forearm",
    "toe": "foot",
    "foot": "shin",
}

# Capsule radius as a fraction of bone length, chosen so the capsules of a standard-proportion
# rig match the segment girths of the de Leva reference body (1.74 m). "generic" is for bones
# that are not recognised as a humanoid segment.
RADIUS_PER_LENGTH = {
    "pelvis": 0.8,
    "spine": 0.5,
    "chest": 0.55,
    "neck": 0.4,
    "head": 0.5,
    "clavicle": 0.25,
    "upper_arm": 0.15,
    "forearm": 0.14,
    "hand": 0.2,
    "thigh": 0.15,
    "shin": 0.11,
    "foot": 0.22,
    "toe": 0.35,
    "generic": 0.15,
}

# Density (kg/m^3) of a bone that is not a recognised humanoid segment, before all masses are
# scaled to the character's total mass. Soft tissue is close to water (de Leva 1996 uses
# 1000-1100 for most segments).
GENERIC_DENSITY_KG_M3 = 1050.0

# Largest rotation (degrees) a ball joint allows away from the rig's rest pose, per role of the
# bone that rotates (its joint is at the bone's head). MuJoCo ball joints limit the total
# rotation angle, so each value is the largest single-axis normal range of motion.
# Source: American Academy of Orthopaedic Surgeons, "Joint Motion: Method of Measuring and
# Recording" (1965), normal adult ranges, as tabulated in Greene & Heckman, "The Clinical
# Measurement of Joint Motion" (AAOS, 1994): lumbar flexion 60, thoracic 40, cervical
# extension 60, head on neck 30, shoulder girdle 30, shoulder flexion 170-180, elbow 150,
# wrist flexion 80, hip flexion 120, knee 135-150, ankle plantarflexion 50, MTP extension 70.
JOINT_CONE_DEG = {
    "spine": 60.0,
    "chest": 40.0,
    "neck": 60.0,
    "head": 30.0,
    "clavicle": 30.0,
    "upper_arm": 170.0,
    "forearm": 150.0,
    "hand": 80.0,
    "thigh": 120.0,
    "shin": 140.0,
    "foot": 50.0,
    "toe": 70.0,
    "generic": 90.0,
}

# Range of motion (degrees) per axis of the joint at the head of a bone of this role, about
# the limb's own axes in the neutral (standing) pose: (flexion, extension, abduction,
# adduction, twist either way). Flexion turns the bone toward FLEXION_DIRECTION (the knee's
# shin backward, the ankle's foot down), abduction away from the body's midline (for the
# trunk and head: to either side), twist is about the bone's own axis. Same source as
# JOINT_CONE_DEG (AAOS normal adult ranges): thoracolumbar flexion 80, extension 25, lateral
# bending 35, rotation 45 (split here between the spine and chest bones); cervical 45 / 45 /
# 45, rotation 60; hip flexion 120, extension 30, abduction 45, adduction 30, rotation 45;
# knee flexion 140; ankle plantarflexion 50, inversion 35; MTP flexion 40, extension 70;
# elbow flexion 150, forearm rotation 80-90; wrist flexion 80, extension 70. The ankle's
# dorsiflexion is the cone's 50, not the 20 of a straight knee: weight-bearing with the knee
# bent it reaches 40-45 (Bennell et al., "Intra-rater and inter-rater reliability of a
# weight-bearing lunge measure of ankle dorsiflexion", Aust. J. Physiother. 44(3), 1998), and
# the stairs sample's placed feet ask 55 of it. A hand bone twists 45: rigs carry part of the
# forearm's rotation in the hand (the lift sample asks 39).
# Where a rig's neutral cannot say which way a joint bends (the palm's facing, an arm
# resting along the body or along the shoulders) the range is the larger of the two ways.
# Hinge joints keep 10 degrees for what the knee and elbow do not do (hyperextension, side
# bending), as the neutral pose's knee or elbow is rarely exactly straight. A role missing
# here (generic bones) keeps its cone only.
JOINT_RANGE_DEG = {
    "spine": (45.0, 25.0, 25.0, 25.0, 30.0),
    "chest": (35.0, 25.0, 25.0, 25.0, 30.0),
    "neck": (45.0, 45.0, 45.0, 45.0, 60.0),
    "head": (30.0, 30.0, 30.0, 30.0, 30.0),
    "clavicle": (30.0, 30.0, 30.0, 30.0, 30.0),
    "upper_arm": (170.0, 60.0, 170.0, 170.0, 90.0),
    "forearm": (150.0, 10.0, 10.0, 10.0, 90.0),
    "hand": (80.0, 80.0, 80.0, 80.0, 45.0),
    "thigh": (120.0, 30.0, 45.0, 30.0, 45.0),
    "shin": (140.0, 10.0, 10.0, 10.0, 30.0),
    "foot": (50.0, 50.0, 30.0, 30.0, 35.0),
    "toe": (40.0, 70.0, 15.0, 15.0, 15.0),
}

# Which way flexion turns a bone of this role in the neutral pose, in the body's own axes:
# "forward", "back" or "down" (the character's up and forward come from its neutral pose).
FLEXION_DIRECTION = {
    "spine": "forward", "chest": "forward", "neck": "forward", "head": "forward",
    "clavicle": "forward", "upper_arm": "forward", "forearm": "forward", "hand": "forward",
    "thigh": "forward", "shin": "back", "foot": "down", "toe": "down",
}

# Strength of each joint (N*m), the joint at the head of a bone of this role: peak isometric
# torque of healthy adult males, rounded. Sources: Anderson, Madigan & Nussbaum, "Maximum
# voluntary joint torque as a function of joint angle and angular velocity", J. Biomechanics
# 40(14), 2007 (hip, knee, ankle); Harbo, Brincks & Andersen, "Maximal isokinetic and isometric
# muscle strength of major muscle groups related to age, body mass, height, and sex in 178
# healthy subjects", Eur. J. Appl. Physiol. 112, 2012 (shoulder, elbow, wrist); Vasavada, Li &
# Delp, "Three-dimensional isometric strength of neck muscles in humans", Spine 26(17), 2001.
# Only the proportions are used: the setting max_torque_nm is the strongest joint's limit.
JOINT_STRENGTH_NM = {
    "spine": 250.0,
    "chest": 150.0,
    "neck": 40.0,
    "head": 25.0,
    "clavicle": 60.0,
    "upper_arm": 80.0,
    "forearm": 70.0,
    "hand": 15.0,
    "thigh": 250.0,
    "shin": 250.0,
    "foot": 180.0,
    "toe": 30.0,
}

# Share of the whole body's mass that a joint of this role carries when standing, beyond the
# limb below it: each leg carries half the body in double support. Joint gains scale with
# max(mass below the joint, this share of the body). The ankle is left at its own mass:
# stiffer ankles fight the floor contact and push the feet into it (measured on the walk).
SUPPORT_SHARE = {
    "thigh": 0.5,
    "shin": 0.5,
}

# How far behind the ankle a foot's heel reaches, in foot bone lengths (ankle to ball): the
# ankle lies about a quarter of the foot's length in front of the heel and the ball about
# 70% (Winter, "Biomechanics and Motor Control of Human Movement", 4th ed., table 4.1
# foot landmarks), so the heel is ~0.5 bone lengths back; 0.4 keeps it inside the shoe.
HEEL_BACK_FRACTION = 0.4
