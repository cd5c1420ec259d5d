# Deployment of auv-mission with Docker Compose. Every container runs the same image
# (Dockerfile), whose entry point is the `auv-mission` command; `command:` is its arguments.
# Today the world model runs as a job that renders the default world into ./out; the bus
# services (a zenohd router and one container per service and the recorder) join this file
# when they exist (issue 5). tests/test_deploy.py checks this file statically.
name: auv-mission

x-auv-mission: &auv-mission
  build: .
  image: auv-mission:latest
  volumes:
    - ./scenarios:/app/scenarios:ro
    - ./out:/out

services:
  world-render:
    <<: *auv-mission
    command: ["world", "render", "--scenario", "/app/scenarios/paper.toml", "--out", "/out/world.png"]
  world-route-problem:
    <<: *auv-mission
    command: ["world", "route-problem", "--scenario", "/app/scenarios/paper.toml", "--out", "/out/route-problem.json"]
