# A raceline cluster: PostgreSQL, the API node (no workers of its own) and
# two worker processes, all on one job store: what docker/test.sh runs as
# containers without compose (its part 3). For users with a registry:
#   docker compose -f docker/compose.yaml up --build
# Then: RACELINE_URL=http://127.0.0.1:8080 cargo test --profile tests --test api
# A worker killed mid-job (`docker kill -s KILL <project>-worker-1`) loses its
# lease; the other worker resumes the job from its stored evaluations and ends
# it with the result its seed gives uninterrupted. More workers:
# --scale worker=N; more API nodes: copies of `api` on other host ports behind
# a load balancer. See docs/http.md, "Cluster on PostgreSQL" and "Container".
x-raceline: &raceline
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: raceline:latest
  environment:
    RUST_LOG: info
    # The shared job store; the API node and every worker name the same database.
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

  api:
    <<: *raceline
    ports:
      - "127.0.0.1:8080:8080"
    # The image's entrypoint is `raceline serve`; its health check asks
    # 127.0.0.1:8080/healthz.
    command:
      - --addr=0.0.0.0:8080
      - --workers=0
      - --queue=64
      - --max-evaluations=1000
      - --cors-origin=http://localhost:3000

  worker:
    <<: *raceline
    # A worker runs `raceline worker` from the same image.
    entrypoint: ["raceline", "worker"]
    command:
      - --workers=1
      - --max-job-seconds=600
      - --lease-seconds=10
      - --drain-seconds=20
      # Each worker's own /metrics and /healthz (scrape every replica).
      - --metrics-addr=0.0.0.0:9100
    deploy:
      replicas: 2
    healthcheck:
      test: ["CMD", "raceline-healthcheck", "127.0.0.1:9100"]
      interval: 10s
      timeout: 3s
      retries: 3

volumes:
  raceline-pg:
