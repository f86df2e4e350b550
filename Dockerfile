# mixmatch on Debian bookworm, in two stages: `build` compiles the server, the CLI and the
# training tool; the runtime stage holds only their shared libraries (found by ldd in the build
# stage, scripts/image-stage.sh), the binaries, the bundled models and a non-root user.
# Build and smoke-test it without a Docker engine: scripts/build-image.sh (deploy/README.md).

FROM debian:bookworm AS build
WORKDIR /src/mixmatch
COPY scripts/install-deps.sh scripts/install-deps.sh
COPY viz/web/package.json viz/web/package-lock.json viz/web/
# npm fetches over HTTPS: a network that intercepts TLS gives its CA bundle as the build secret
# ca-bundle (scripts/build-image.sh passes the host's); it is mounted for this step only.
RUN --mount=type=secret,id=ca-bundle,target=/run/secrets/ca-bundle \
    if [ -s /run/secrets/ca-bundle ]; then export npm_config_cafile=/run/secrets/ca-bundle; fi \
 && bash scripts/install-deps.sh --build
COPY . .
# A portable build: no -march=native inside an image that may run elsewhere.
RUN MIXMATCH_CMAKE_ARGS="-DMIXMATCH_NATIVE=OFF -DMIXMATCH_BUILD_BENCH=OFF" \
    bash scripts/build.sh release mixmatch-server mixmatch mixmatch-train \
 && bash scripts/image-stage.sh build/release /stage

FROM debian:bookworm
# The runtime libraries the binaries link (the build stage's list) and tini as PID 1: it hands
# SIGTERM to the server (which drains, then exits 0) and reaps the health checks' processes.
COPY --from=build /stage/runtime-packages.txt /tmp/runtime-packages.txt
# Without the documentation, manual pages and translations of what it installs.
RUN printf '%s\n' 'path-exclude /usr/share/doc/*' 'path-include /usr/share/doc/*/copyright' \
      'path-exclude /usr/share/man/*' 'path-exclude /usr/share/locale/*' \
      >/etc/dpkg/dpkg.cfg.d/01-mixmatch-nodoc \
 && apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      tini $(cat /tmp/runtime-packages.txt) \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin /tmp/runtime-packages.txt \
 && useradd --system --uid 10001 --user-group --home-dir /var/lib/mixmatch --create-home \
      --shell /usr/sbin/nologin mixmatch \
 && mkdir -p /models /data/sbu /etc/mixmatch
COPY --from=build /stage/bin/ /usr/local/bin/
COPY --from=build /stage/models/ /opt/mixmatch/models/
# /models: more model folders (<name>/<version>/; pass --models /models); /data/sbu: the SBU
# data set for mixmatch-train and the augmentation jobs; /var/lib/mixmatch: the jobs database
# (--jobs-db /var/lib/mixmatch/jobs.db); /etc/mixmatch: a tokens file and TLS key pair.
VOLUME ["/models", "/data/sbu", "/var/lib/mixmatch"]
ENV MIXMATCH_SBU_DIR=/data/sbu
USER 10001:10001
WORKDIR /var/lib/mixmatch
EXPOSE 50051 9464
# Health is grpc.health.v1 on the gRPC port (SERVING once the models load, NOT_SERVING while
# draining); change the address here if --port changes.
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
  CMD ["/usr/local/bin/mixmatch", "--server", "127.0.0.1:50051", "--retries", "1", \
       "--timeout", "2s", "health"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/bin/tini", "--", "/usr/local/bin/mixmatch-server"]
# A container must listen beyond its loopback; the server refuses that without tokens or TLS
# unless told (--insecure yes). For anything but a trusted network, mount a tokens file and
# replace "--insecure yes" with "--tokens-file /etc/mixmatch/tokens.txt" (deploy/README.md).
CMD ["--models", "/opt/mixmatch/models", "--host", "0.0.0.0", "--port", "50051", \
     "--metrics-host", "0.0.0.0", "--metrics-port", "9464", "--insecure", "yes"]
