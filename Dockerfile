# tpdg service image: build the release binary, ship it with the config and models.
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked

FROM debian:bookworm-slim
WORKDIR /opt/tpdg
COPY --from=build /src/target/release/tpdg /usr/local/bin/tpdg
COPY config ./config
COPY models ./models
COPY examples ./examples
ENTRYPOINT ["tpdg"]
CMD ["solve", "--mode", "full", "examples/nominal.json"]
