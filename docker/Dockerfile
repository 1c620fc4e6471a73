# A legoeca worker image: generation and benchmark runs on a cluster node (CPU, OSMesa/EGL).
# Build from the repository root:  docker build -f docker/Dockerfile -t legoeca .
FROM python:3.11-slim-bookworm
RUN apt-get update \
 && apt-get install -y --no-install-recommends libosmesa6 libegl1 libegl-mesa0 libgl1-mesa-dri \
    libgl1 make \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/legoeca
COPY . .
RUN make install VENV=/opt/venv
ENV PATH=/opt/venv/bin:$PATH PYOPENGL_PLATFORM=osmesa
ENTRYPOINT ["legoeca"]
CMD ["--help"]
