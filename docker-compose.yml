# The cell as one container per service, each a client of one Zenoh router
# that authenticates it (user and password) and lets it do only what its
# role needs (cell-config/zenoh/router.json5; docs/deployment.md).
# Every container uses the same image and the same configuration files.
# Run a job from the host (the router is published on 127.0.0.1 only):
#   rfa job --zenoh-config cell-config/zenoh/operator.json5 --connect tcp/127.0.0.1:7447 --json
# Check this file without an engine: docker-compose config -q
x-service: &service
  image: rfa-cell:latest
  volumes:
    # Parts are watched: edit cell-config/parts/ on the host, no restart.
    - ./cell-config:/cell-config:ro
  depends_on: [router]

services:
  router:
    build: .
    image: rfa-cell:latest
    command: ["router", "--zenoh-config", "/cell-config/zenoh/router.json5"]
    volumes: ["./cell-config:/cell-config:ro"]
    ports:
      - "127.0.0.1:7447:7447"

  geometry:
    <<: *service
    command: ["serve", "geometry", "--zenoh-config", "/cell-config/zenoh/geometry.json5", "--config", "/cell-config"]

  grasp-solver:
    <<: *service
    command: ["serve", "grasp-solver", "--zenoh-config", "/cell-config/zenoh/grasp-solver.json5", "--config", "/cell-config"]

  cell-sim:
    <<: *service
    command: ["serve", "cell-sim", "--zenoh-config", "/cell-config/zenoh/cell-sim.json5", "--config", "/cell-config"]

  sequencer:
    <<: *service
    command: ["serve", "sequencer", "--zenoh-config", "/cell-config/zenoh/sequencer.json5", "--config", "/cell-config"]
    volumes:
      - "./cell-config:/cell-config:ro"
      # The sequencer's results journals (cell.journal_dir, beside the config).
      - "./out:/out"

  monitor:
    <<: *service
    command: ["serve", "monitor", "--zenoh-config", "/cell-config/zenoh/monitor.json5", "--config", "/cell-config", "--rerun", "save", "/recordings/cell.rrd"]
    volumes:
      - "./cell-config:/cell-config:ro"
      - "./recordings:/recordings"
