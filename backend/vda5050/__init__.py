"""VDA 5050 2.1 master control: vendor vehicles on MQTT as robots of the fleet (issue 22).

`bridge.Vda5050Bridge` runs inside the server when `LABFLEET_VDA5050_BROKER_URL` is set.
Each registered vehicle (kind `vda5050`: manufacturer, serial number, interface name)
appears to the fleet hub as a robot session, as a LabFleet agent does: the hub assigns and
cancels its jobs, grants its elevator leases and takes its state; `vehicle.VehicleSession`
turns those into VDA 5050 orders and instant actions and the vehicle's `state` and
`connection` messages into job events and robot state. docs/vda5050.md is the mapping.
"""
