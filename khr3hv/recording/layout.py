"""The viewer's default layout for a recording: the robot in 3-D with the
controller's events below, the time series beside them."""

from __future__ import annotations

from khr3hv.recording import entities as E

# The robot stands about 0.36 m tall at the origin and walks along +x.
EYE_POSITION = [0.45, -0.85, 0.35]
EYE_TARGET = [0.1, 0.0, 0.17]


def blueprint():
    """Default viewer layout. View contents are explicit entity paths or a
    trailing `/**`: Rerun's query expressions have no inner wildcards."""
    import rerun.blueprint as rrb

    def ts(name, *paths):
        return rrb.TimeSeriesView(name=name, contents=list(paths))

    def per_side(q):
        return [E.foot(s, q) for s in E.SIDES]

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(
                    name="robot",
                    origin="/",
                    contents=[f"{E.WORLD}/**"],
                    eye_controls=rrb.EyeControls3D(
                        kind=rrb.Eye3DKind.Orbital,
                        position=EYE_POSITION,
                        look_target=EYE_TARGET,
                        eye_up=[0, 0, 1],
                    ),
                ),
                rrb.TextLogView(name="controller events", origin=E.EVENTS),
                row_shares=[3, 1],
            ),
            rrb.Vertical(
                *(
                    ts(
                        f"{s} foot: V_out, ADC, V_REF [V]",
                        E.foot(s, "V_out"),
                        E.foot(s, "adc"),
                        E.V_REF,
                    )
                    for s in E.SIDES
                ),
                ts(
                    "torso IMU: gyro [rad/s], tilt estimate [rad]",
                    E.imu("gyro"),
                    E.imu("tilt"),
                ),
                ts("pad force f_press [N]", *per_side("f_press")),
                ts("sensor deflection z [m]", *per_side("z")),
                ts("leg x positions (Fig. 5) [m]", f"{E.LEGS_X}/**"),
                ts(
                    "controller: phase, stance, steps [code, side, count]",
                    *(E.controller(q) for q in E.CONTROLLER_STATE),
                ),
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(expanded=True),
        rrb.SelectionPanel(expanded=True),
        rrb.TimePanel(expanded=True),
    )
