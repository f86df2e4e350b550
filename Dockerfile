# mixmatch on Debian bookworm: the reaction server with the bundled default model.
FROM debian:bookworm
WORKDIR /src/mixmatch
COPY scripts/install-deps.sh scripts/install-deps.sh
COPY viz/web/package.json viz/web/package-lock.json viz/web/
RUN bash scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
# A portable build: no -march=native inside an image that may run elsewhere.
RUN MIXMATCH_CMAKE_ARGS="-DMIXMATCH_NATIVE=OFF" bash scripts/build.sh release
# The tools (mixmatch-train, mixmatch) are in build/release too; mount SBU at /data/sbu for them.
ENV MIXMATCH_SBU_DIR=/data/sbu
EXPOSE 50051 9464
ENTRYPOINT ["/src/mixmatch/build/release/server/mixmatch-server"]
CMD ["--models", "/src/mixmatch/models", "--port", "50051", "--metrics-port", "9464"]
