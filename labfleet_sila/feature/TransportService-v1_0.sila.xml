<?xml version="1.0" encoding="utf-8" ?>
<Feature SiLA2Version="1.0" FeatureVersion="1.0" MaturityLevel="Draft" Originator="org.labfleet" Category="transport"
         xmlns="http://www.sila-standard.org"
         xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
         xsi:schemaLocation="http://www.sila-standard.org https://gitlab.com/SiLA2/sila_base/raw/master/schema/FeatureDefinition.xsd">
  <Identifier>TransportService</Identifier>
  <DisplayName>Transport Service</DisplayName>
  <Description>Plate transports between the lab's stations by LabFleet's mobile robots, across floors and
    elevators. A transport is a LabFleet job: the robot drives to the source station, grasps the plate, carries it
    to the destination station and places it there. This server is a client of the LabFleet server (RRC): the jobs,
    stations and robots are the RRC's.</Description>
  <Command>
    <Identifier>Transport</Identifier>
    <DisplayName>Transport</DisplayName>
    <Description>Move a plate from the Source station to the Destination station. The intermediate responses follow
      the job (its status, phase, robot and estimated times of pickup and delivery) as they change; the command ends
      when the plate is placed at the destination (the job's 'delivered' milestone), before the robot has driven back
      to its charger. The execution's estimated remaining time is the time to the estimated delivery.</Description>
    <Observable>Yes</Observable>
    <Parameter>
      <Identifier>Source</Identifier>
      <DisplayName>Source</DisplayName>
      <Description>The station id where the robot grasps the plate (see the Stations property).</Description>
      <DataType>
        <DataTypeIdentifier>StationId</DataTypeIdentifier>
      </DataType>
    </Parameter>
    <Parameter>
      <Identifier>Destination</Identifier>
      <DisplayName>Destination</DisplayName>
      <Description>The station id where the robot places the plate (see the Stations property).</Description>
      <DataType>
        <DataTypeIdentifier>StationId</DataTypeIdentifier>
      </DataType>
    </Parameter>
    <Parameter>
      <Identifier>Priority</Identifier>
      <DisplayName>Priority</DisplayName>
      <Description>0 to 10, higher runs first; the LabFleet web app's default is 5.</Description>
      <DataType>
        <Constrained>
          <DataType>
            <Basic>Integer</Basic>
          </DataType>
          <Constraints>
            <MinimalInclusive>0</MinimalInclusive>
            <MaximalInclusive>10</MaximalInclusive>
          </Constraints>
        </Constrained>
      </DataType>
    </Parameter>
    <Parameter>
      <Identifier>ExternalRef</Identifier>
      <DisplayName>External Reference</DisplayName>
      <Description>The caller's own reference for the transport (an order or sample id), kept on the LabFleet job and
        sent with its webhooks; empty for none.</Description>
      <DataType>
        <Constrained>
          <DataType>
            <Basic>String</Basic>
          </DataType>
          <Constraints>
            <MaximalLength>256</MaximalLength>
          </Constraints>
        </Constrained>
      </DataType>
    </Parameter>
    <Response>
      <Identifier>JobId</Identifier>
      <DisplayName>Job Id</DisplayName>
      <Description>The LabFleet job id of the transport.</Description>
      <DataType>
        <Basic>Integer</Basic>
      </DataType>
    </Response>
    <Response>
      <Identifier>DeliveredAt</Identifier>
      <DisplayName>Delivered At</DisplayName>
      <Description>When the plate was placed at the destination.</Description>
      <DataType>
        <Basic>Timestamp</Basic>
      </DataType>
    </Response>
    <Response>
      <Identifier>DeliveredStation</Identifier>
      <DisplayName>Delivered Station</DisplayName>
      <Description>The station where the plate was placed.</Description>
      <DataType>
        <Basic>String</Basic>
      </DataType>
    </Response>
    <IntermediateResponse>
      <Identifier>JobId</Identifier>
      <DisplayName>Job Id</DisplayName>
      <Description>The LabFleet job id of the transport.</Description>
      <DataType>
        <Basic>Integer</Basic>
      </DataType>
    </IntermediateResponse>
    <IntermediateResponse>
      <Identifier>Status</Identifier>
      <DisplayName>Status</DisplayName>
      <Description>The job's status: queued, assigned or running.</Description>
      <DataType>
        <Basic>String</Basic>
      </DataType>
    </IntermediateResponse>
    <IntermediateResponse>
      <Identifier>Phase</Identifier>
      <DisplayName>Phase</DisplayName>
      <Description>The robot's phase in the job (to_source, grasping, to_destination, placing, ...); empty before
        the robot has started.</Description>
      <DataType>
        <Basic>String</Basic>
      </DataType>
    </IntermediateResponse>
    <IntermediateResponse>
      <Identifier>RobotId</Identifier>
      <DisplayName>Robot Id</DisplayName>
      <Description>The robot the job is assigned to; empty while it is queued.</Description>
      <DataType>
        <Basic>String</Basic>
      </DataType>
    </IntermediateResponse>
    <IntermediateResponse>
      <Identifier>PickedUpAt</Identifier>
      <DisplayName>Picked Up At</DisplayName>
      <Description>When the robot had the plate from the source on board (the source station is free again); empty
        before that.</Description>
      <DataType>
        <DataTypeIdentifier>OptionalTimestamp</DataTypeIdentifier>
      </DataType>
    </IntermediateResponse>
    <IntermediateResponse>
      <Identifier>EstimatedPickup</Identifier>
      <DisplayName>Estimated Pickup</DisplayName>
      <Description>The LabFleet server's estimate of when the plate will be picked up; empty when it has none.</Description>
      <DataType>
        <DataTypeIdentifier>OptionalTimestamp</DataTypeIdentifier>
      </DataType>
    </IntermediateResponse>
    <IntermediateResponse>
      <Identifier>EstimatedDelivery</Identifier>
      <DisplayName>Estimated Delivery</DisplayName>
      <Description>The LabFleet server's estimate of when the plate will be placed at the destination; empty when it
        has none.</Description>
      <DataType>
        <DataTypeIdentifier>OptionalTimestamp</DataTypeIdentifier>
      </DataType>
    </IntermediateResponse>
    <DefinedExecutionErrors>
      <Identifier>UnknownStation</Identifier>
      <Identifier>TransportRefused</Identifier>
      <Identifier>JobFailed</Identifier>
      <Identifier>JobCancelled</Identifier>
      <Identifier>FleetUnreachable</Identifier>
    </DefinedExecutionErrors>
  </Command>
  <Command>
    <Identifier>CancelTransport</Identifier>
    <DisplayName>Cancel Transport</DisplayName>
    <Description>Cancel a transport by its LabFleet job id. A robot under way stops at a safe point (never in an
      elevator car), puts a plate it holds back at the source and drives home; the Transport command of that job ends
      with the JobCancelled error.</Description>
    <Observable>No</Observable>
    <Parameter>
      <Identifier>JobId</Identifier>
      <DisplayName>Job Id</DisplayName>
      <Description>The LabFleet job id (the Transport command's JobId).</Description>
      <DataType>
        <Basic>Integer</Basic>
      </DataType>
    </Parameter>
    <DefinedExecutionErrors>
      <Identifier>UnknownJob</Identifier>
      <Identifier>JobEnded</Identifier>
      <Identifier>FleetUnreachable</Identifier>
    </DefinedExecutionErrors>
  </Command>
  <Property>
    <Identifier>Stations</Identifier>
    <DisplayName>Stations</DisplayName>
    <Description>The stations of the building's current map: what Transport may name as source or destination.</Description>
    <Observable>No</Observable>
    <DataType>
      <List>
        <DataType>
          <DataTypeIdentifier>Station</DataTypeIdentifier>
        </DataType>
      </List>
    </DataType>
    <DefinedExecutionErrors>
      <Identifier>FleetUnreachable</Identifier>
    </DefinedExecutionErrors>
  </Property>
  <Property>
    <Identifier>Robots</Identifier>
    <DisplayName>Robots</DisplayName>
    <Description>The fleet's robots and their state (connected, status, floor, batteries, current job); a
      subscription gets the current list first, then every change.</Description>
    <Observable>Yes</Observable>
    <DataType>
      <List>
        <DataType>
          <DataTypeIdentifier>Robot</DataTypeIdentifier>
        </DataType>
      </List>
    </DataType>
    <DefinedExecutionErrors>
      <Identifier>FleetUnreachable</Identifier>
    </DefinedExecutionErrors>
  </Property>
  <DefinedExecutionError>
    <Identifier>UnknownStation</Identifier>
    <DisplayName>Unknown Station</DisplayName>
    <Description>The source or the destination is not a station of the current map; the message names which.</Description>
  </DefinedExecutionError>
  <DefinedExecutionError>
    <Identifier>TransportRefused</Identifier>
    <DisplayName>Transport Refused</DisplayName>
    <Description>The LabFleet server refused the transport for another reason (the message says which), e.g. the
      server's API key of this SiLA server lacks the operator role.</Description>
  </DefinedExecutionError>
  <DefinedExecutionError>
    <Identifier>JobFailed</Identifier>
    <DisplayName>Job Failed</DisplayName>
    <Description>The job failed before the plate was delivered; the message gives the job id and the reason
      (wrong_points, arm_failure, elevator_failure, door_failure, battery_low, lost, robot_disconnected).</Description>
  </DefinedExecutionError>
  <DefinedExecutionError>
    <Identifier>JobCancelled</Identifier>
    <DisplayName>Job Cancelled</DisplayName>
    <Description>The job was cancelled (over SiLA, the web app or the REST API) before the plate was delivered.</Description>
  </DefinedExecutionError>
  <DefinedExecutionError>
    <Identifier>FleetUnreachable</Identifier>
    <DisplayName>Fleet Unreachable</DisplayName>
    <Description>The LabFleet server could not be reached, or answered only 'busy', for longer than this SiLA
      server waits. A job already submitted goes on in the fleet; the message gives its id.</Description>
  </DefinedExecutionError>
  <DefinedExecutionError>
    <Identifier>UnknownJob</Identifier>
    <DisplayName>Unknown Job</DisplayName>
    <Description>There is no LabFleet job with that id.</Description>
  </DefinedExecutionError>
  <DefinedExecutionError>
    <Identifier>JobEnded</Identifier>
    <DisplayName>Job Ended</DisplayName>
    <Description>The job has already ended (completed, failed or cancelled): there is nothing to cancel.</Description>
  </DefinedExecutionError>
  <DataTypeDefinition>
    <Identifier>StationId</Identifier>
    <DisplayName>Station Id</DisplayName>
    <Description>A station id of the building's map, e.g. st_sample_prep.</Description>
    <DataType>
      <Constrained>
        <DataType>
          <Basic>String</Basic>
        </DataType>
        <Constraints>
          <MinimalLength>1</MinimalLength>
          <MaximalLength>256</MaximalLength>
        </Constraints>
      </Constrained>
    </DataType>
  </DataTypeDefinition>
  <DataTypeDefinition>
    <Identifier>OptionalTimestamp</Identifier>
    <DisplayName>Optional Timestamp</DisplayName>
    <Description>A timestamp, or none: a list of at most one element.</Description>
    <DataType>
      <Constrained>
        <DataType>
          <List>
            <DataType>
              <Basic>Timestamp</Basic>
            </DataType>
          </List>
        </DataType>
        <Constraints>
          <MaximalElementCount>1</MaximalElementCount>
        </Constraints>
      </Constrained>
    </DataType>
  </DataTypeDefinition>
  <DataTypeDefinition>
    <Identifier>OptionalInteger</Identifier>
    <DisplayName>Optional Integer</DisplayName>
    <Description>An integer, or none: a list of at most one element.</Description>
    <DataType>
      <Constrained>
        <DataType>
          <List>
            <DataType>
              <Basic>Integer</Basic>
            </DataType>
          </List>
        </DataType>
        <Constraints>
          <MaximalElementCount>1</MaximalElementCount>
        </Constraints>
      </Constrained>
    </DataType>
  </DataTypeDefinition>
  <DataTypeDefinition>
    <Identifier>Station</Identifier>
    <DisplayName>Station</DisplayName>
    <Description>A station of the map: a place where a robot grasps or places plates, or a charger.</Description>
    <DataType>
      <Structure>
        <Element>
          <Identifier>Id</Identifier>
          <DisplayName>Id</DisplayName>
          <Description>The station id that Transport takes.</Description>
          <DataType>
            <Basic>String</Basic>
          </DataType>
        </Element>
        <Element>
          <Identifier>Name</Identifier>
          <DisplayName>Name</DisplayName>
          <Description>The station's name as the lab calls it.</Description>
          <DataType>
            <Basic>String</Basic>
          </DataType>
        </Element>
        <Element>
          <Identifier>Floor</Identifier>
          <DisplayName>Floor</DisplayName>
          <Description>The floor number the station is on.</Description>
          <DataType>
            <Basic>Integer</Basic>
          </DataType>
        </Element>
        <Element>
          <Identifier>Kind</Identifier>
          <DisplayName>Kind</DisplayName>
          <Description>The kind of station (e.g. station, charger).</Description>
          <DataType>
            <Basic>String</Basic>
          </DataType>
        </Element>
      </Structure>
    </DataType>
  </DataTypeDefinition>
  <DataTypeDefinition>
    <Identifier>Battery</Identifier>
    <DisplayName>Battery</DisplayName>
    <Description>One battery of a robot.</Description>
    <DataType>
      <Structure>
        <Element>
          <Identifier>Name</Identifier>
          <DisplayName>Name</DisplayName>
          <Description>main (drive) or aux (arm, computer).</Description>
          <DataType>
            <Basic>String</Basic>
          </DataType>
        </Element>
        <Element>
          <Identifier>Percent</Identifier>
          <DisplayName>Percent</DisplayName>
          <Description>State of charge, 0 to 100.</Description>
          <DataType>
            <Basic>Real</Basic>
          </DataType>
        </Element>
        <Element>
          <Identifier>Charging</Identifier>
          <DisplayName>Charging</DisplayName>
          <Description>Whether the battery is charging.</Description>
          <DataType>
            <Basic>Boolean</Basic>
          </DataType>
        </Element>
      </Structure>
    </DataType>
  </DataTypeDefinition>
  <DataTypeDefinition>
    <Identifier>Robot</Identifier>
    <DisplayName>Robot</DisplayName>
    <Description>A robot of the fleet as the LabFleet server sees it.</Description>
    <DataType>
      <Structure>
        <Element>
          <Identifier>Id</Identifier>
          <DisplayName>Id</DisplayName>
          <Description>The robot id, e.g. 1A.</Description>
          <DataType>
            <Basic>String</Basic>
          </DataType>
        </Element>
        <Element>
          <Identifier>Name</Identifier>
          <DisplayName>Name</DisplayName>
          <Description>The robot's name.</Description>
          <DataType>
            <Basic>String</Basic>
          </DataType>
        </Element>
        <Element>
          <Identifier>Connected</Identifier>
          <DisplayName>Connected</DisplayName>
          <Description>Whether the robot's agent is connected to the LabFleet server.</Description>
          <DataType>
            <Basic>Boolean</Basic>
          </DataType>
        </Element>
        <Element>
          <Identifier>Status</Identifier>
          <DisplayName>Status</DisplayName>
          <Description>unknown, unavailable, error, idle, executing or charging.</Description>
          <DataType>
            <Basic>String</Basic>
          </DataType>
        </Element>
        <Element>
          <Identifier>Floor</Identifier>
          <DisplayName>Floor</DisplayName>
          <Description>The floor the robot is on; empty when not known.</Description>
          <DataType>
            <DataTypeIdentifier>OptionalInteger</DataTypeIdentifier>
          </DataType>
        </Element>
        <Element>
          <Identifier>Batteries</Identifier>
          <DisplayName>Batteries</DisplayName>
          <Description>The robot's batteries as it last reported them.</Description>
          <DataType>
            <List>
              <DataType>
                <DataTypeIdentifier>Battery</DataTypeIdentifier>
              </DataType>
            </List>
          </DataType>
        </Element>
        <Element>
          <Identifier>CurrentJob</Identifier>
          <DisplayName>Current Job</DisplayName>
          <Description>The LabFleet job id the robot is running; empty when none.</Description>
          <DataType>
            <DataTypeIdentifier>OptionalInteger</DataTypeIdentifier>
          </DataType>
        </Element>
      </Structure>
    </DataType>
  </DataTypeDefinition>
</Feature>
