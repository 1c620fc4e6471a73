# A legoeca worker image: generation and benchmark runs on a cluster node, CPU rendering with
# Mesa OSMesa (EGL for GPU nodes), Dask for the cluster executors. Build from the repository root:
#   docker build -f docker/Dockerfile -t legoeca .
# Every version is pinned: the base image tag, the Debian packages, and every Python
# distribution (docker/requirements.txt, installed with --no-deps so nothing else is resolved).
# Checked without a Docker engine by docker/check_image.py (see docker/README.md).
FROM python:3.11.7-slim-bookworm

# Mesa's offscreen GL: OSMesa (the CPU default) and EGL (GPU nodes, or software)
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
    libosmesa6=22.3.6-1+deb12u2 libegl1=1.6.0-1 libegl-mesa0=22.3.6-1+deb12u2 \
    libgl1-mesa-dri=22.3.6-1+deb12u2 libgl1=1.6.0-1 \
 && rm -rf /var/lib/apt/lists/*

RUN useradd --create-home --uid 1000 legoeca

# the CPU build of torch comes from PyTorch's index (override it for a mirror)
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
# Dask workers started from this image run without the sampling profiler (docs/CLUSTER.md)
ENV VIRTUAL_ENV=/opt/venv PATH=/opt/venv/bin:$PATH PIP_NO_CACHE_DIR=1 PYOPENGL_PLATFORM=osmesa \
    DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False
WORKDIR /opt/legoeca
COPY docker/requirements.txt /opt/legoeca/docker/requirements.txt
RUN python -m venv /opt/venv \
 && pip install --no-deps --extra-index-url "$TORCH_INDEX" -r docker/requirements.txt
COPY pyproject.toml README.md /opt/legoeca/
COPY legoeca /opt/legoeca/legoeca
COPY benchmark /opt/legoeca/benchmark
RUN pip install --no-deps --no-build-isolation /opt/legoeca

USER 1000
WORKDIR /home/legoeca
HEALTHCHECK --interval=5m --timeout=90s CMD ["legoeca", "doctor", "--check"]
CMD ["legoeca", "--help"]
