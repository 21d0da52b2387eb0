# One image for every service: `rfa serve <name> --connect tcp/router:7447`.
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release -p rfa-cell

FROM debian:bookworm-slim
COPY --from=build /src/target/release/rfa /usr/local/bin/rfa
COPY cell-config /cell-config
WORKDIR /
ENTRYPOINT ["rfa"]
