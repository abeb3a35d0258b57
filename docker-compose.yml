# Server and simulated robots. Robot tokens: create them once with
#   docker compose run --rm server labfleet user robot-token 1A --charger ch_2a
# and put them into .env as ROBOT_1A_TOKEN=..., ROBOT_2B_TOKEN=..., ROBOT_3C_TOKEN=...
services:
  server:
    build: .
    ports: ["8000:8000", "8080:8080"]
    environment:
      LABFLEET_ADMIN_PASSWORD: ${LABFLEET_ADMIN_PASSWORD:?set an admin password in .env}
      LABFLEET_SECRET_KEY: ${LABFLEET_SECRET_KEY:?set a secret key in .env}
      LABFLEET_ENVIRONMENT: production
    volumes: ["labfleet-data:/data"]

  sim:
    build: .
    # robots on 9100-9102, then the elevator controller (9103) and the door controller (9104)
    command: labfleet sim --robots 1A,2B,3C --speed 1 --host 0.0.0.0 --port-base 9100
    expose: ["9100", "9101", "9102", "9103", "9104"]

  agent-1a: &agent
    build: .
    depends_on: [server, sim]
    command: labfleet agent --robot-id 1A --server ws://server:8000/api/v1/robots/ws --rmc sim:9100 --charger ch_2a --controller E1=sim:9103 --controller D2=sim:9104
    environment:
      LABFLEET_AGENT_TOKEN: ${ROBOT_1A_TOKEN:?}
  agent-2b:
    <<: *agent
    command: labfleet agent --robot-id 2B --server ws://server:8000/api/v1/robots/ws --rmc sim:9101 --charger ch_2b --controller E1=sim:9103 --controller D2=sim:9104
    environment:
      LABFLEET_AGENT_TOKEN: ${ROBOT_2B_TOKEN:?}
  agent-3c:
    <<: *agent
    command: labfleet agent --robot-id 3C --server ws://server:8000/api/v1/robots/ws --rmc sim:9102 --controller E1=sim:9103 --controller D2=sim:9104
    environment:
      LABFLEET_AGENT_TOKEN: ${ROBOT_3C_TOKEN:?}

volumes:
  labfleet-data:
