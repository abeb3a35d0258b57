"""Everything tunable about the simulated world, in one validated place.

Defaults model the paper's H20 robot with a StarGazer (paper 3.1-3.2) in world units:
metres, degrees, world seconds, percent.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class SimSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")

    speed: float = Field(1.0, gt=0, description="time factor: world seconds per real second")
    seed: int = 1

    # Motion: differential drive, executed in small world-time steps.
    step: float = Field(0.025, gt=0, description="motion step, world seconds")
    # At high speed a 25 ms world step would be microseconds of real time; never step more
    # often than this in real time (poses are exact at step ends, sensors interpolate).
    min_real_step: float = Field(0.002, gt=0, description="shortest motion step, real seconds")
    max_speed: float = Field(1.0, gt=0, description="m/s")
    turn_rate: float = Field(60.0, gt=0, description="deg/s for ROTATE")
    robot_radius: float = Field(0.25, gt=0, description="m, for doors and walls")
    distance_sigma: float = Field(0.01, ge=0, description="relative distance error per MOVE")
    drift_sigma: float = Field(0.3, ge=0, description="heading drift, deg per metre")
    rotation_sigma: float = Field(0.5, ge=0, description="rotation error per ROTATE, deg")

    # StarGazer (paper 3.1-3.2).
    view_radius: float = Field(1.25, gt=0, description="m, horizontal, landmark visible within")
    sensor_rate: float = Field(10.0, gt=0, description="readings per world second")
    sensor_height: float = Field(1.0, ge=0, description="m above the floor")
    xy_sigma: float = Field(0.02, ge=0, description="m")
    theta_sigma: float = Field(1.0, ge=0, description="deg")
    min_clearance: float = Field(1.1, gt=0, description="m; closer landmarks read badly (3.1)")
    multi_id: bool = False
    multi_id_far_first: bool = Field(
        False, description="multi-ID lines list the farther landmark first (a firmware quirk)"
    )
    garbage_rate: float = Field(0.0, ge=0, le=1, description="share of garbage lines")
    misread_rate: float = Field(0.0, ge=0, le=1, description="share of lines with a wrong ID")

    # Batteries, percent. Main drives, aux runs the arm and computer.
    main_per_metre: float = Field(0.05, ge=0)
    main_per_minute: float = Field(0.1, ge=0)
    aux_per_minute: float = Field(0.15, ge=0)
    aux_per_arm_op: float = Field(0.2, ge=0)
    charge_per_minute: float = Field(1.0, ge=0, description="both batteries, on the charger")
    battery_scale: float = Field(1.0, ge=0, description="multiplies every drain rate")
    dock_tolerance: float = Field(0.05, gt=0, description="m from the charger node")

    # Arm and stations.
    station_tolerance: float = Field(0.10, gt=0, description="m from the station node")
    press_tolerance: float = Field(0.015, gt=0, description="m from the button centre")
    arm_reach: float = Field(1.0, gt=0, description="m, horizontal from the robot centre")
    arm_time: float = Field(4.0, ge=0, description="world s per GRASP/PLACE")
    press_time: float = Field(2.0, ge=0, description="world s per ARM PRESS")
    fail_arm: float = Field(0.0, ge=0, le=1, description="GRASP/PLACE failure rate")
    fail_press: float = Field(0.0, ge=0, le=1, description="rate of presses that miss")

    # Arm camera: the first cabin-panel frame of each ride is taken past a passenger's
    # shoulder that covers most of the panel, until the robot moves (issue 18: look again).
    panel_occluded_first: bool = False

    # Ultrasonic.
    sonar_max: float = Field(4.0, gt=0, description="m")

    # Elevators and doors.
    door_motion_time: float = Field(1.5, gt=0, description="world s to open or close")
    door_stuck: float = Field(0.0, ge=0, le=1, description="rate of elevator doors sticking")
    controller_offline: bool = False
    auto_door_range: float = Field(3.0, gt=0, description="m; an auto door opens within it")
    door_hold: float = Field(10.0, gt=0, description="world s a controlled door stays open")
    poll: float = Field(0.1, gt=0, description="world s between door/car state checks")
    door_open_delay: float = Field(0.0, ge=0, description="world s from OPEN to the door moving")
    stuck_doors: list[str] = Field(default_factory=list, description="door ids that never open")
    dead_chargers: list[str] = Field(
        default_factory=list, description="charger station ids that give no charging current"
    )
