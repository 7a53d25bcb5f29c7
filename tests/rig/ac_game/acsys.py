"""Stand-in for Assetto Corsa's ``acsys`` module: the channel names the plugin asks for.

The game's constants are opaque handles; here each is its own name, which the stand-in
``ac.getCarState`` looks up in the stand-in car (``game.py``).
"""


class CS:
    """Car-state channels (``ac.getCarState(car_id, acsys.CS.X)``)."""

    AccG = "AccG"
    Aero = "Aero"
    BestLap = "BestLap"
    Brake = "Brake"
    CGHeight = "CGHeight"
    CamberRad = "CamberRad"
    Clutch = "Clutch"
    CurrentTyresCoreTemp = "CurrentTyresCoreTemp"
    DY = "DY"
    DynamicPressure = "DynamicPressure"
    Gas = "Gas"
    Gear = "Gear"
    LapCount = "LapCount"
    LapInvalidated = "LapInvalidated"
    LastFF = "LastFF"
    Load = "Load"
    LocalAngularVelocity = "LocalAngularVelocity"
    LocalVelocity = "LocalVelocity"
    Mz = "Mz"
    NdSlip = "NdSlip"
    NormalizedSplinePosition = "NormalizedSplinePosition"
    RPM = "RPM"
    SlipAngle = "SlipAngle"
    SlipRatio = "SlipRatio"
    SpeedKMH = "SpeedKMH"
    SpeedMS = "SpeedMS"
    Steer = "Steer"
    SuspensionTravel = "SuspensionTravel"
    ThermalState = "ThermalState"
    TyreContactPoint = "TyreContactPoint"
    TyreHeadingVector = "TyreHeadingVector"
    TyreLoadedRadius = "TyreLoadedRadius"
    TyreRadius = "TyreRadius"
    TyreSlip = "TyreSlip"
    Velocity = "Velocity"
    WheelAngularSpeed = "WheelAngularSpeed"
    WorldPosition = "WorldPosition"


class WHEELS:
    """Wheel indices of per-wheel channels."""

    FL, FR, RL, RR = 0, 1, 2, 3
