# mixmatch on Debian bookworm: build and run the tools (the server joins when it lands).
FROM debian:bookworm
WORKDIR /src/mixmatch
COPY scripts/install-deps.sh scripts/install-deps.sh
RUN bash scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
# A portable build: no -march=native inside an image that may run elsewhere.
RUN MIXMATCH_CMAKE_ARGS="-DMIXMATCH_NATIVE=OFF" bash scripts/build.sh release
# Mount the SBU data set at /data/sbu.
ENV MIXMATCH_SBU_DIR=/data/sbu
ENTRYPOINT ["/src/mixmatch/build/release/tools/mixmatch-train"]
CMD ["data", "stats", "--sbu", "/data/sbu"]
