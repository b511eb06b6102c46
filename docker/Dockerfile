# The raceline image: `FROM scratch` with the release binary, the shared
# libraries `ldd` lists for it, a health-check program, a non-root user and
# the database in a volume. No shell, no package manager, no CA certificates
# (the service makes no TLS connections: PostgreSQL is reached without TLS).
#
# With a container registry (the build stage starts from the Rust image):
#   docker build -f docker/Dockerfile -t raceline .
#   podman build --format docker --ignorefile docker/Dockerfile.dockerignore -f docker/Dockerfile -t raceline .
# Without one, from a binary built on the machine (what docker/test.sh and CI do):
#   sh docker/rootfs.sh target/release/raceline target/docker
#   podman build --format docker --build-arg RACELINE_ROOTFS=prebuilt -f docker/Dockerfile -t raceline target/docker
# Both paths run docker/rootfs.sh on a release binary, so both images hold
# the same files; the only difference is the CPU the binary is built for:
# the build stage builds for any x86-64 (it sets RUSTFLAGS), a checkout's
# binary targets x86-64-v3 (.cargo/config.toml). Stages that the chosen
# RACELINE_ROOTFS does not need are not built (BuildKit, buildah).
ARG RACELINE_ROOTFS=source

FROM rust:1-slim-bookworm AS build
WORKDIR /src
COPY . .
RUN RUSTFLAGS="-C target-cpu=x86-64" cargo build --release --locked --bin raceline \
    && sh docker/rootfs.sh target/release/raceline /image

FROM scratch AS source
COPY --from=build /image/rootfs/ /
COPY --from=build --chown=10001:10001 /image/data/ /var/lib/

FROM scratch AS prebuilt
COPY rootfs/ /
COPY --chown=10001:10001 data/ /var/lib/

FROM ${RACELINE_ROOTFS}
ENV PATH=/usr/local/bin RUST_LOG=info
USER 10001:10001
WORKDIR /var/lib/raceline
VOLUME ["/var/lib/raceline"]
EXPOSE 8080
# GET /healthz on the serve address below; a worker's is its --metrics-addr
# (compose.yaml gives the workers theirs).
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
    CMD ["raceline-healthcheck", "127.0.0.1:8080"]
# SIGTERM drains: running jobs get --drain-seconds, then resume at the next
# start (or on another worker of a PostgreSQL cluster). The same image runs
# the workers: `--entrypoint raceline` and `worker ...` (compose.yaml).
STOPSIGNAL SIGTERM
ENTRYPOINT ["raceline", "serve"]
CMD ["--addr", "0.0.0.0:8080", "--db", "/var/lib/raceline/raceline.db", "--drain-seconds", "20"]
