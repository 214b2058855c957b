# trustmarl: SUMO on-ramp experiments, CPU only.
#   docker build -t trustmarl .
#   docker run --rm -v "$PWD/results:/work/results" trustmarl run experiments/quick.yaml
# See docs/cluster.md (also for Dask workers built from this image).
FROM python:3.11-slim

# System libraries the eclipse-sumo and libsumo wheels link against that python:3.11-slim lacks
# (checked against ldd by tests/test_docker_libs.py).
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        libgl1 \
        libx11-6 \
        libxext6 \
        libxrender1 \
        libatomic1 \
    && rm -rf /var/lib/apt/lists/*

ENV PIP_NO_CACHE_DIR=1 \
    PYTHONUNBUFFERED=1 \
    TRUSTMARL_NETWORKS_DIR=/opt/trustmarl/networks \
    TRUSTMARL_POLICIES_DIR=/opt/trustmarl/policies \
    TRUSTMARL_CACHE_DIR=/tmp/trustmarl-cache

# CPU torch first, from its own index, so the project's torch pin does not pull CUDA wheels.
RUN pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu

WORKDIR /opt/trustmarl
COPY pyproject.toml README.md ./
COPY trustmarl_cli ./trustmarl_cli
COPY networks ./networks
COPY experiments ./experiments
COPY policies ./policies
RUN pip install ".[dask]"

# Matrices are read relative to /work; results/<name> lands in the mounted /work/results.
WORKDIR /work
RUN cp -r /opt/trustmarl/experiments /work/experiments
ENTRYPOINT ["trustmarl"]
CMD ["--help"]
