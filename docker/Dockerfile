# The formation binaries in a slim runtime image (multi-stage).
#   build:   podman build -f docker/Dockerfile -t formation .   (or docker build)
#   run:     docker/compose.yaml, one container per robot
# BASE: any Debian 12 (bookworm) image; where no registry is reachable, make
# one with docker/make_base_image.sh and pass --build-arg BASE=localhost/formation-base:bookworm.
ARG BASE=debian:bookworm-slim

# Build stage: compilers and -dev packages, the project built and installed into /opt/formation.
FROM ${BASE} AS build
COPY deploy/install-deps.sh /tmp/install-deps.sh
RUN bash /tmp/install-deps.sh --build-only && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DFORMATION_BUILD_TESTS=OFF \
 && cmake --build /build \
 && cmake --install /build --prefix /opt/formation \
 && bash docker/runtime-packages.sh $(find /opt/formation/bin -type f -perm -u+x ! -name '*.py') \
      > /opt/formation/share/formation/runtime-packages.txt

# Runtime stage: the binaries and the packages of the libraries they load
# (found by runtime-packages.sh), the discovery server, openssl for the
# security material; no compilers, no headers.
FROM ${BASE} AS runtime
COPY --from=build /opt/formation/share/formation/runtime-packages.txt /tmp/runtime-packages.txt
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      $(cat /tmp/runtime-packages.txt) fastdds-tools openssl \
 && rm -rf /var/lib/apt/lists/* /tmp/runtime-packages.txt
COPY --from=build /opt/formation /opt/formation
ENV PATH=/opt/formation/bin:$PATH
WORKDIR /var/lib/formation
ENTRYPOINT ["formation"]
CMD ["--help"]
