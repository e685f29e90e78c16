# clpsweep on one Docker host: a coordinator and any number of workers.
#
# From deploy/docker/ (see deploy/README.md, "Docker compose"):
#
#   mkdir -m 700 secrets
#   openssl rand -hex 32 > secrets/client.token
#   openssl rand -hex 32 > secrets/worker.token
#   chmod 644 secrets/*.token   # the containers run as uid 10001; the 0700
#                               # folder keeps other host users out
#   docker compose build
#   docker compose up -d --scale worker=4
#   docker compose run --rm client submit --preset fig4 --wait
#
# Tokens reach the programs only as files under /run/secrets/ (compose
# secrets), never through the environment.

x-image: &image
  image: clpsweep:0.1.0
  build:
    context: ../..
    dockerfile: deploy/docker/Dockerfile

services:
  coordinator:
    <<: *image
    command:
      - clpsweep-server
      - --listen
      - 0.0.0.0:7461
      - --db
      - /var/lib/clpsweep/clpsweep.db
      - --client-token-file
      - /run/secrets/client_token
      - --worker-token-file
      - /run/secrets/worker_token
      - --metrics-listen
      - 0.0.0.0:9461
      - --shutdown-grace
      - "10"
    secrets:
      - client_token
      - worker_token
    volumes:
      - coordinator-data:/var/lib/clpsweep
    ports:
      # Published on the host's loopback only; widen the address (and turn
      # on TLS, deploy/README.md) to let workers on other hosts in.
      - "127.0.0.1:7461:7461"
      - "127.0.0.1:9461:9461"
    # Serving means answering an authenticated RPC, not only accepting TCP.
    healthcheck:
      test:
        - CMD
        - clpsweep
        - list
        - --limit
        - "1"
        - --server
        - 127.0.0.1:7461
        - --token-file
        - /run/secrets/client_token
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s
    # More than --shutdown-grace, so that running calls finish.
    stop_grace_period: 30s
    restart: unless-stopped

  worker:
    <<: *image
    # Scaled with `docker compose up --scale worker=N`; give each worker as
    # many threads as the CPUs it may use (cpus: below).
    command:
      - clpsweep-worker
      - --coordinator
      - coordinator:7461
      - --token-file
      - /run/secrets/worker_token
      - --threads
      - "2"
      - --grace
      - "30"
    secrets:
      - worker_token
    cpus: 2
    depends_on:
      coordinator:
        condition: service_healthy
    # On SIGTERM a worker finishes and uploads the jobs in hand within
    # --grace (30 s) and hands back those it could not finish; the extra
    # time covers the uploads. Docker sends SIGKILL when this runs out.
    stop_grace_period: 90s
    restart: unless-stopped

  # The client, for one-off service commands (the client token is added to
  # every command; engine commands such as `simulate` need no coordinator:
  # run those with `docker run --rm clpsweep:0.1.0 clpsweep simulate ...`):
  #   docker compose run --rm client list
  #   docker compose run --rm client submit --preset fig4 --wait
  client:
    <<: *image
    profiles: ["client"]
    entrypoint:
      - /bin/sh
      - -c
      - exec clpsweep "$$@" --token-file /run/secrets/client_token
      - clpsweep
    command: ["list"]
    environment:
      CLPSWEEP_SERVER: coordinator:7461
    secrets:
      - client_token
    depends_on:
      coordinator:
        condition: service_healthy

secrets:
  client_token:
    file: ./secrets/client.token
  worker_token:
    file: ./secrets/worker.token

volumes:
  # A fixed name, whatever the compose project is called; back it up with
  # `docker compose exec coordinator` ... (deploy/README.md, "Backups").
  coordinator-data:
    name: clpsweep-coordinator-data
