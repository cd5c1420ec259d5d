# compose.yaml under security (issue 17, docs/security.md): every session authenticates with its
# role's credentials and the router checks every message against default-deny access rules.
# Write the folder first (once; it holds the passwords and keys, readable by its owner alone):
#
#   auv-mission security init security --vehicles auv1,auv2,auv3 --listen tls/0.0.0.0:7447 --connect tls/router:7447 --tls --host router --host localhost --mount /security
#
# then lay this file over compose.yaml:
#
#   docker compose -f compose.yaml -f compose.secure.yaml up -d router world route_planner path_planner vehicle recorder
#   docker compose -f compose.yaml -f compose.secure.yaml run --rm mission
#
# The services take the folder from AUV_MISSION_SECURITY and the router's endpoint from their role's
# config (AUV_ZENOH_CONNECT is emptied: an endpoint given would replace it). Each vehicle process
# flies its own vehicle alone (its role's rules name it). Machines outside compose connect with
# their role's file, e.g. `auv-mission status --security security --role observer` once the files'
# endpoint names the router's host. Without --tls, use tcp/ endpoints in the init command.
x-secure: &secure
  environment:
    AUV_MISSION_SECURITY: /security
    AUV_ZENOH_CONNECT: ""
  volumes:
    - ./security:/security:ro

services:
  router:
    command: ["--config", "/security/router.json5"]
    volumes:
      - ./security:/security:ro
  world:
    <<: *secure
    command: ["serve", "world"]
  route_planner:
    <<: *secure
    command: ["serve", "route_planner"]
  path_planner:
    <<: *secure
    command: ["serve", "path_planner"]
  vehicle:
    <<: *secure
    command: ["serve", "vehicle", "--vehicle", "auv1", "--only-vehicle"]
  recorder:
    <<: *secure
    command: ["serve", "recorder", "--out", "/out/bus.mcap"]
  mission:
    <<: *secure
    command: ["run", "--scenario", "/app/scenarios/paper.toml", "--out", "/out/mission"]
  fleet:
    <<: *secure
    command: ["serve", "fleet"]
  auv1:
    <<: *secure
    command: ["serve", "vehicle", "--vehicle", "auv1", "--only-vehicle"]
  auv2:
    <<: *secure
    command: ["serve", "vehicle", "--vehicle", "auv2", "--only-vehicle"]
  auv3:
    <<: *secure
    command: ["serve", "vehicle", "--vehicle", "auv3", "--only-vehicle"]
  fleet-mission:
    <<: *secure
    command: ["run", "--scenario", "/app/scenarios/fleet.toml", "--out", "/out/fleet"]
  foxglove:
    <<: *secure
    command: ["serve", "foxglove", "--host", "0.0.0.0", "--port", "8765"]
  world-render:
    command: ["world", "render", "--scenario", "/app/scenarios/paper.toml", "--out", "/out/world.png"]
