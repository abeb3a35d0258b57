"""The robot gateway: robot websockets served by processes of their own (issue 16).

At 1,000 robots sending state at 10 Hz the server's event loop was saturated by the robot
sockets alone (websocket framing, parsing and validating 10,000 messages a second). With
`LABFLEET_ROBOT_GATEWAY_PROCESSES` > 0, `labfleet serve` hands each robot connection to a
gateway process as soon as its request head names the robot socket (the socket itself is
passed over a Unix socket, so robots keep the one URL). The gateway does the websocket
handshake, framing, parsing, the hello checks and the rate limit, and sends the server one
batch of the newest state of each robot per tick; hello, job events, lease messages and
acks are forwarded one by one, in order. The server authenticates every connection (the
tokens stay in the hub) and runs the same robot session against the hub as the
in-process route does.

- `rules`: what both the in-process route and the gateway check (one source).
- `wire`: the frames between the server and a gateway process.
- `process`: the gateway process (`python -m backend.gateway.process`).
- `link`: the server's side: starts the processes, hands sockets over, feeds the hub.
"""
