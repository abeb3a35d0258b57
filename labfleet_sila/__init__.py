"""LabFleet's SiLA 2 server: lab schedulers submit and follow transports over SiLA 2.

A process of its own (`labfleet sila`) and a client of the RRC: it talks to the LabFleet
server over the REST API with an API key, like a LIMS, and owns no fleet state. The
feature it serves is `feature/TransportService-v1_0.sila.xml`; `generated/` is what
sila2's code generator made of it (regenerate, never edit: see docs/lims.md).
"""
