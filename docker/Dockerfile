# raceline HTTP service. Build from the repository root:
#   docker build -f docker/Dockerfile -t raceline .
# The built-in tracks are compiled into the binary (include_str!); the track
# files are also copied to /usr/share/raceline/tracks for reference.

FROM rust:1-slim-bookworm AS build
WORKDIR /src
# Dependencies first, so that code changes do not rebuild them.
COPY Cargo.toml Cargo.lock ./
RUN mkdir -p src benches \
    && echo 'fn main() {}' > src/main.rs \
    && touch src/lib.rs \
    && echo 'fn main() {}' > benches/laptime.rs \
    && echo 'fn main() {}' > benches/load.rs \
    && echo 'fn main() {}' > benches/paper_bo.rs \
    && echo 'fn main() {}' > benches/vehicles.rs \
    && echo 'fn main() {}' > benches/circuits.rs \
    && cargo build --release --locked --bin raceline \
    && rm -rf src benches
COPY src src
COPY tracks tracks
COPY vehicles vehicles
COPY web web
COPY openapi.yaml openapi.yaml
COPY benches benches
RUN touch src/main.rs src/lib.rs && cargo build --release --locked --bin raceline

FROM debian:bookworm-slim
RUN apt-get update \
    && apt-get install -y --no-install-recommends curl ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /var/lib/raceline --create-home raceline
COPY --from=build /src/target/release/raceline /usr/local/bin/raceline
COPY tracks /usr/share/raceline/tracks
USER raceline
WORKDIR /var/lib/raceline
VOLUME ["/var/lib/raceline"]
EXPOSE 8080
ENV RUST_LOG=info
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
# SIGTERM drains: running jobs get --drain-seconds, then resume at the next
# start (or on another worker of a PostgreSQL cluster). The same image runs
# `raceline worker` with `--entrypoint raceline` and `worker ...` (compose.yaml).
STOPSIGNAL SIGTERM
ENTRYPOINT ["raceline", "serve"]
CMD ["--addr", "0.0.0.0:8080", "--db", "/var/lib/raceline/raceline.db", "--drain-seconds", "20"]
