"""The simulated world: robots (the RMC of paper 3.5), StarGazer, elevators, doors.

Everything runs in one asyncio process on a `WorldClock` whose time factor (`--speed`)
lets tests run a whole job in seconds. Each robot is a TCP server speaking
docs/rmc-protocol.md; each elevator has an automated controller (AEC, paper 3.4) and each
controlled door a door controller, also on TCP. Start it with `labfleet sim` or
`robot_agent.sim.world.World`.
"""
