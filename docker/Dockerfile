# The territory game server. Build from the repository root:
#   docker build -f docker/Dockerfile -t territory .
# The build steps are the README's: `cargo build --release --locked`, then `territory serve`.

FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin territory

FROM debian:bookworm-slim
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates curl \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /data --create-home territory
COPY --from=build /src/target/release/territory /usr/local/bin/territory
USER territory
WORKDIR /data
ENV TERRITORY_HTTP=0.0.0.0:8080 \
    TERRITORY_GRPC=0.0.0.0:50051 \
    TERRITORY_DB=sqlite:///data/territory.db \
    TERRITORY_LOG_FORMAT=json
EXPOSE 8080 50051
VOLUME ["/data"]
HEALTHCHECK --interval=10s --timeout=3s --start-period=120s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/readyz || exit 1
ENTRYPOINT ["territory"]
CMD ["serve"]
