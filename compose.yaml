# Deployment of auv-mission with Docker Compose: the layout of docs/architecture.md on real machines.
# A zenohd router (the official eclipse/zenoh image) and one container per service and the
# recorder, all from the project image (Dockerfile, entry point `auv-mission`; `command:` is its
# arguments), all connecting to the router with the same options. `mission` flies one mission
# through them (`auv-mission run --endpoint ...` uses the services it finds there and records the
# mission into ./out/mission). tests/test_deploy.py checks this file statically.
#
#   docker compose up -d router world route_planner path_planner vehicle recorder
#   docker compose run --rm mission
#   docker compose down
#
# A fleet of three (issue 15): the `fleet` profile adds the fleet service and one vehicle container
# per vehicle (each serves only its own keys, auv/<name>/vehicle/start), in place of `vehicle`:
#
#   docker compose --profile fleet up -d router world route_planner path_planner recorder fleet auv1 auv2 auv3
#   docker compose run --rm fleet-mission
#
# The live view (issue 16): the `live` profile serves whatever flies on the bus to Foxglove over its
# WebSocket protocol on port 8765 (Foxglove: Open connection, Foxglove WebSocket, ws://HOST:8765):
#
#   docker compose --profile live up -d foxglove
name: auv-mission

x-logging: &logging  # each container's log rotates as the supervisor's logs do (10 MB, 3 kept)
  driver: json-file
  options:
    max-size: 10m
    max-file: "4"

x-auv-mission: &auv-mission
  build: .
  image: auv-mission:latest
  restart: unless-stopped
  logging: *logging
  depends_on: [router]
  environment:
    AUV_ZENOH_CONNECT: tcp/router:7447
  volumes:
    - ./scenarios:/app/scenarios:ro
    - ./out:/out

services:
  router:
    image: eclipse/zenoh:1.10.2
    restart: unless-stopped  # every service comes back by itself to the restarted router
    logging: *logging
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports:
      - "7447:7447"
  world:
    <<: *auv-mission
    command: ["serve", "world", "--connect", "tcp/router:7447"]
  route_planner:
    <<: *auv-mission
    command: ["serve", "route_planner", "--connect", "tcp/router:7447"]
  path_planner:
    <<: *auv-mission
    command: ["serve", "path_planner", "--connect", "tcp/router:7447"]
    deploy:
      replicas: 2  # the two share the queries: each is computed by one, the least loaded (docs/architecture.md#replicas)
  vehicle:
    <<: *auv-mission
    command: ["serve", "vehicle", "--connect", "tcp/router:7447"]
  recorder:
    <<: *auv-mission
    command: ["serve", "recorder", "--connect", "tcp/router:7447", "--out", "/out/bus.mcap"]
  mission:
    <<: *auv-mission
    restart: "no"
    depends_on: [router, world, route_planner, path_planner, vehicle]
    profiles: [job]
    command: ["run", "--scenario", "/app/scenarios/paper.toml", "--endpoint", "tcp/router:7447", "--out", "/out/mission"]
  fleet:
    <<: *auv-mission
    profiles: [fleet]
    command: ["serve", "fleet", "--connect", "tcp/router:7447"]
  auv1:
    <<: *auv-mission
    profiles: [fleet]
    command: ["serve", "vehicle", "--connect", "tcp/router:7447", "--vehicle", "auv1", "--only-vehicle"]
  auv2:
    <<: *auv-mission
    profiles: [fleet]
    command: ["serve", "vehicle", "--connect", "tcp/router:7447", "--vehicle", "auv2", "--only-vehicle"]
  auv3:
    <<: *auv-mission
    profiles: [fleet]
    command: ["serve", "vehicle", "--connect", "tcp/router:7447", "--vehicle", "auv3", "--only-vehicle"]
  fleet-mission:
    <<: *auv-mission
    restart: "no"
    depends_on: [router, world, route_planner, path_planner, fleet, auv1, auv2, auv3]
    profiles: [job]
    command: ["run", "--scenario", "/app/scenarios/fleet.toml", "--endpoint", "tcp/router:7447", "--out", "/out/fleet"]
  foxglove:
    <<: *auv-mission
    profiles: [live]
    command: ["serve", "foxglove", "--connect", "tcp/router:7447", "--host", "0.0.0.0", "--port", "8765"]
    ports:
      - "8765:8765"
  world-render:
    <<: *auv-mission
    restart: "no"
    depends_on: []
    profiles: [job]
    command: ["world", "render", "--scenario", "/app/scenarios/paper.toml", "--out", "/out/world.png"]
