# A raceline cluster: PostgreSQL, two API nodes (no workers of their own)
# and two worker processes, all on one job store.
#   docker compose -f docker/compose.yaml up --build --scale worker=2
# Then: RACELINE_URL=http://127.0.0.1:8080 cargo test --release --test api
# (node api-1 on 8080, api-2 on 8081; put a load balancer in front of both).
# Scale the workers with --scale worker=N; any number of API nodes can be
# added like api-2. See docs/http.md, "Cluster on PostgreSQL".
x-raceline: &raceline
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: raceline:latest
  environment:
    RUST_LOG: info
    # The shared job store; every node and worker names the same database.
    RACELINE_DB: postgres://raceline:raceline@postgres:5432/raceline
    # Set to require a bearer token for writes (the black-box suite expects none).
    RACELINE_TOKEN: ${RACELINE_TOKEN:-}
  depends_on:
    postgres:
      condition: service_healthy
  stop_grace_period: 30s
  restart: unless-stopped

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: raceline
      POSTGRES_PASSWORD: raceline
      POSTGRES_DB: raceline
    volumes:
      - raceline-pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U raceline -d raceline"]
      interval: 2s
      timeout: 3s
      retries: 30
    restart: unless-stopped

  api-1:
    <<: *raceline
    ports:
      - "127.0.0.1:8080:8080"
    command:
      - --addr=0.0.0.0:8080
      - --workers=0
      - --queue=64
      - --max-evaluations=1000
      - --cors-origin=http://localhost:3000

  api-2:
    <<: *raceline
    ports:
      - "127.0.0.1:8081:8080"
    command:
      - --addr=0.0.0.0:8080
      - --workers=0
      - --queue=64
      - --max-evaluations=1000
      - --cors-origin=http://localhost:3000

  worker:
    <<: *raceline
    # The image's entrypoint is `raceline serve`; a worker runs `raceline worker`.
    entrypoint: ["raceline", "worker"]
    command:
      - --workers=2
      - --max-job-seconds=600
      - --lease-seconds=10
      - --drain-seconds=20
      # Each worker's own /metrics and /healthz (scrape every replica).
      - --metrics-addr=0.0.0.0:9100
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:9100/healthz"]
      interval: 10s
      timeout: 3s
      retries: 3

volumes:
  raceline-pg:
