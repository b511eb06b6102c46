# docker compose -f docker/compose.yaml up --build
# Then: RACELINE_URL=http://127.0.0.1:8080 cargo test --release --test api
services:
  raceline:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: raceline:latest
    ports:
      - "127.0.0.1:8080:8080"
    environment:
      RUST_LOG: info
      # Set to require a bearer token for writes (the black-box suite expects none).
      RACELINE_TOKEN: ${RACELINE_TOKEN:-}
    command:
      - --addr=0.0.0.0:8080
      - --db=/var/lib/raceline/raceline.db
      - --workers=2
      - --queue=64
      - --max-evaluations=1000
      - --max-job-seconds=600
      - --drain-seconds=20
      - --cors-origin=http://localhost:3000
    volumes:
      - raceline-data:/var/lib/raceline
    stop_grace_period: 30s
    restart: unless-stopped
volumes:
  raceline-data:
