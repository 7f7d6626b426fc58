"""The one-line summary of a bake's report (the operators' message, the CLI's output)."""


def summary_line(report):
    """One line a person can read: frames, time, error, fall or divergence, warnings."""
    tracking = report["tracking"]
    fell = f"fell at frame {report['fall_frame']}" if report["fell"] else "did not fall"
    stood = [event["standing_frame"] for event in report.get("get_up") or ()
             if event["standing_frame"] is not None]
    if report["fell"] and stood:
        fell += f", got up by frame {stood[-1]}"
    if report.get("diverged"):
        fell = f"diverged at frame {report['diverged_frame']}"
    load = report.get("load")
    if load:
        held = "dropped it at frame {}".format(load["drop_frame"]) if load["dropped"] else (
            f"held it {load['held_frames']} frames")
        fell += f", carried '{load['object']}' ({load['mass_kg']:g} kg): {held}"
    help_ = report.get("external_help")
    carried = ""
    if help_ and help_["ground_share_planted"] is not None:
        carried = (f"ground carried {help_['ground_share_planted']:.0%} of the weight, the pin "
                   f"{help_['mean_fraction_of_weight']:.0%}, ")
    return (f"Baked {report['frames']} frames of '{report['armature']}' in "
            f"{report['timing_s']['total']:.2f} s: mean joint error "
            f"{tracking['mean_joint_error_rad']:.3f} rad, root error "
            f"{tracking['mean_root_position_error_m'] * 100:.1f} cm, {carried}{fell} "
            f"-> action '{report['output_action']}'"
            + (f" and track 'Ragdoll' on '{report['armature']}'"
               if report.get("source_action") else "")
            + _controls(report.get("control_rig"))
            + "".join(f"; warning: {warning}" for warning in report["warnings"]))


def _controls(controls):
    """' (its N controls; deform bones within x cm, y rad)' of a bake onto a control rig."""
    if not controls:
        return ""
    return (f" (on its {len(controls['controls'])} controls; deform bones within "
            f"{controls['max_position_error_m'] * 100:.2f} cm, "
            f"{controls['max_rotation_error_rad']:.3f} rad of the physics)")
