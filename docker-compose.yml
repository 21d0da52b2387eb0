# The cell as one container per service around a Zenoh router.
# The router image is pinned to the zenoh crate's version (1.10.2).
# Run a job from the host:  rfa job --connect tcp/127.0.0.1:7447 --json
services:
  router:
    image: eclipse/zenoh:1.10.2
    command: ["--no-multicast-scouting", "--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "127.0.0.1:7447:7447"

  geometry:
    build: .
    image: rfa-cell:latest
    command: ["serve", "geometry", "--connect", "tcp/router:7447", "--listen", "tcp/0.0.0.0:0", "--config", "/cell-config"]
    volumes:
      # Parts are watched: edit cell-config/parts/ on the host, no restart.
      - ./cell-config:/cell-config:ro
    depends_on: [router]

  grasp-solver:
    image: rfa-cell:latest
    command: ["serve", "grasp-solver", "--connect", "tcp/router:7447", "--listen", "tcp/0.0.0.0:0", "--config", "/cell-config"]
    volumes: ["./cell-config:/cell-config:ro"]
    depends_on: [router, geometry]

  cell-sim:
    image: rfa-cell:latest
    command: ["serve", "cell-sim", "--connect", "tcp/router:7447", "--listen", "tcp/0.0.0.0:0", "--config", "/cell-config"]
    volumes: ["./cell-config:/cell-config:ro"]
    depends_on: [router, geometry]

  sequencer:
    image: rfa-cell:latest
    command: ["serve", "sequencer", "--connect", "tcp/router:7447", "--listen", "tcp/0.0.0.0:0", "--config", "/cell-config"]
    volumes: ["./cell-config:/cell-config:ro"]
    depends_on: [router, geometry]

  monitor:
    image: rfa-cell:latest
    command: ["serve", "monitor", "--connect", "tcp/router:7447", "--listen", "tcp/0.0.0.0:0", "--config", "/cell-config", "--rerun", "save", "/recordings/cell.rrd"]
    volumes:
      - "./cell-config:/cell-config:ro"
      - "./recordings:/recordings"
    depends_on: [router, geometry]
