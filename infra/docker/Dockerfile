# One image for the control plane and every Ray worker. TORCH_INDEX picks the torch build:
#   CPU:  docker build --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cpu -f infra/docker/Dockerfile .
#   CUDA: docker build --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cu128 -f infra/docker/Dockerfile .
FROM python:3.11-slim
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
RUN apt-get update && apt-get install -y --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 git \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml README.md ./
COPY pipeline pipeline
COPY services services
COPY workers workers
COPY api api
COPY migrations migrations
RUN pip install --no-cache-dir "$(grep -oE '"torch==[^"]+"' pyproject.toml | tr -d '"')" --index-url "$TORCH_INDEX" \
    && pip install --no-cache-dir . \
    && pip install --no-cache-dir "ray[default]==$(grep -oE '"ray==[^"]+"' pyproject.toml | tr -d '"' | cut -d= -f3)"
ENV MUJOCO_GL=egl WARP_CACHE_PATH=/data/warp-cache UNIMO_HOME=/data
