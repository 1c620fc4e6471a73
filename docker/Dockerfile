# A legoeca worker image: generation and benchmark runs on a cluster node, CPU rendering with
# Mesa OSMesa (EGL for GPU nodes), Dask and dask-jobqueue for the cluster executors.
# Build from the repository root with `make image` (docker/README.md), which first fetches
# every Python wheel on the host (scripts/fetch-wheels.sh, from docker/requirements.txt): the
# build installs them with --no-index and needs no network for Python at all.
# The base is a build argument: an official Python image by default; a Debian base made by
# mmdebstrap (scripts/image-base.sh, which already holds the Mesa packages) where no registry
# can be reached. Every version is pinned: the base tag, the Debian packages, every wheel.
ARG BASE=python:3.11.7-slim-bookworm
FROM ${BASE}

# Mesa's offscreen GL: OSMesa (the CPU default) and EGL (GPU nodes, or software). A base that
# already has them (the mmdebstrap one) skips apt-get, and so the network.
ARG MESA_PACKAGES="libosmesa6=22.3.6-1+deb12u2 libegl1=1.6.0-1 libegl-mesa0=22.3.6-1+deb12u2 libgl1-mesa-dri=22.3.6-1+deb12u2 libgl1=1.6.0-1 libglu1-mesa=9.0.2-1.1"
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
# the pins are in MESA_PACKAGES, which hadolint cannot read (check_image.py lint checks them)
# hadolint ignore=DL3008,SC2086
RUN names=$(for p in ${MESA_PACKAGES}; do printf '%s ' "${p%%=*}"; done); \
    have=$(dpkg-query -W -f '${Package}=${Version}\n' $names 2>/dev/null | sort | xargs); \
    if [ "$have" = "$(printf '%s\n' ${MESA_PACKAGES} | sort | xargs)" ]; then \
      echo "Mesa is in the base image: $have"; \
    else \
      apt-get update \
      && apt-get install -y --no-install-recommends ${MESA_PACKAGES} \
      && rm -rf /var/lib/apt/lists/*; \
    fi

RUN useradd --create-home --uid 1000 legoeca

# Dask workers started from this image run without the sampling profiler (docs/guide/cluster.md, "Dask worker settings")
ENV VIRTUAL_ENV=/opt/venv PATH=/opt/venv/bin:$PATH PIP_NO_CACHE_DIR=1 PYOPENGL_PLATFORM=osmesa \
    DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False
WORKDIR /opt/legoeca
# the wheels come from the host (scripts/fetch-wheels.sh); nothing is downloaded here
COPY docker/requirements.txt /opt/legoeca/docker/requirements.txt
RUN --mount=type=bind,source=docker/wheels,target=/tmp/wheels \
    python3 -m venv /opt/venv \
 && pip install --no-index --find-links /tmp/wheels --no-deps -r docker/requirements.txt
COPY pyproject.toml README.md /opt/legoeca/
COPY legoeca /opt/legoeca/legoeca
COPY benchmark /opt/legoeca/benchmark
RUN pip install --no-index --no-deps --no-build-isolation /opt/legoeca

USER 1000
WORKDIR /home/legoeca
HEALTHCHECK --interval=5m --timeout=90s CMD ["legoeca", "doctor", "--check"]
CMD ["legoeca", "--help"]
