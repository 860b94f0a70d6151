# tpdg guidance service. Multi-stage: build the release binary, ship it on a slim runtime
# with the shipped models and default config, as a non-root user.
FROM rust:1-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock build.rs ./
COPY proto ./proto
COPY src ./src
COPY benches ./benches
COPY config ./config
# The shipped models are compiled into the binary (and copied below for `models.dir`).
COPY models ./models
# The playground page (GET /) is compiled in too.
COPY web ./web
RUN cargo build --release --locked --bin tpdg

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends curl ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home /opt/tpdg tpdg
WORKDIR /opt/tpdg
COPY --from=build /src/target/release/tpdg /usr/local/bin/tpdg
COPY config ./config
COPY models ./models
COPY examples/nominal.json ./examples/nominal.json
USER tpdg
ENV TPDG__SERVER__LISTEN=0.0.0.0:8080
ENV TPDG__SERVER__GRPC_LISTEN=0.0.0.0:50051
EXPOSE 8080 50051
HEALTHCHECK --interval=10s --timeout=2s --start-period=5s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/livez || exit 1
ENTRYPOINT ["tpdg", "serve"]
