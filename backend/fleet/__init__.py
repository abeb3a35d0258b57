"""The fleet: live robot state, dispatcher, elevator leases, events bus, and their one owner."""
