# mixmatch on Debian bookworm: the reaction server with the bundled default model.
FROM debian:bookworm
WORKDIR /src/mixmatch
COPY scripts/install-deps.sh scripts/install-deps.sh
COPY viz/web/package.json viz/web/package-lock.json viz/web/
RUN bash scripts/install-deps.sh --build && rm -rf /var/lib/apt/lists/*
COPY . .
# A portable build: no -march=native inside an image that may run elsewhere.
RUN MIXMATCH_CMAKE_ARGS="-DMIXMATCH_NATIVE=OFF" bash scripts/build.sh release
# The tools (mixmatch-train, mixmatch) are in build/release too; mount SBU at /data/sbu for them.
ENV MIXMATCH_SBU_DIR=/data/sbu
EXPOSE 50051 9464
ENTRYPOINT ["/src/mixmatch/build/release/server/mixmatch-server"]
# A container must listen beyond its loopback; the server refuses that without tokens or TLS
# unless told (--insecure yes). For anything but a trusted network, mount a tokens file and
# replace "--insecure yes" with "--tokens-file /etc/mixmatch/tokens.txt" (server/README.md).
CMD ["--models", "/src/mixmatch/models", "--host", "0.0.0.0", "--port", "50051", \
     "--metrics-host", "0.0.0.0", "--metrics-port", "9464", "--insecure", "yes"]
