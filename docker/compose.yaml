# A sketch: today one service runs the in-process simulator (`agentd run`).
# The router + N robot daemons (`agentd start ...` over Zenoh) come with the daemon issue;
# see docker/README.md.
#   docker compose -f docker/compose.yaml up --build
name: agentd

services:
  doorway:
    build:
      context: ..                  # the repository root
      dockerfile: docker/Dockerfile
    image: agentd:latest
    command:
      - run
      - doorway
      - --robots
      - "4"
      - --trials
      - "5"
      - --seed
      - "0"
      - --json
    # for plots: add `--plot /out/doorway.png`; the host folder docker/out/ must then exist and be
    # writable by the container's user: mkdir -p docker/out; export AGENTD_UID=$(id -u) AGENTD_GID=$(id -g)
    user: "${AGENTD_UID:-1000}:${AGENTD_GID:-1000}"
    volumes:
      - ./out:/out
