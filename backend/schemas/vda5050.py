"""The VDA 5050 master control as the API shows it: its broker, counts, vehicles."""

from __future__ import annotations

from pydantic import BaseModel, Field


class Vda5050VehicleStatus(BaseModel):
    robot_id: str
    manufacturer: str
    serial_number: str
    online: bool = Field(description="its session is attached to the fleet")
    order_id: str | None = Field(None, description="the order the master control runs on it")
    invalid: dict[str, int] = Field(
        default_factory=dict, description="its messages ignored, by reason"
    )


class Vda5050Status(BaseModel):
    enabled: bool = Field(description="false: LABFLEET_VDA5050_BROKER_URL is not set")
    broker: str | None = None
    interface: str | None = None
    connected: bool = False
    received: int = 0
    accepted: int = 0
    published: int = 0
    invalid: dict[str, int] = Field(
        default_factory=dict,
        description="ignored incoming messages by reason: topic, too_large, bad_json, schema, "
        "identity, unknown_vehicle, out_of_order",
    )
    unknown_vehicles: list[str] = Field(
        default_factory=list, description="manufacturer/serial of the last unknown vehicles heard"
    )
    vehicles: list[Vda5050VehicleStatus] = Field(default_factory=list)


class PauseRequest(BaseModel):
    paused: bool = Field(description="true: startPause; false: stopPause")
