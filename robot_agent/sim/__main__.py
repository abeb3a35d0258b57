"""`python -m robot_agent.sim --map FILE --robots 1A,2B ...` (same options as `labfleet sim`)."""

from robot_agent.sim.cli import main

raise SystemExit(main())
