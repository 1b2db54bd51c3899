# CUDA image with prismatic_cab installed (GPU training/eval). Build from the repo root:
#   docker build -f docker/Dockerfile -t prismatic-cab .
#   docker run --gpus all --ipc=host -v $PWD/runs:/opt/prismatic_cab/runs prismatic-cab \
#       python vla_scripts/inspect_model.py --config_path configs/cab_paligemma_3b.yaml
# TORCH_INDEX selects the CUDA build of torch (match it to your driver).
FROM nvidia/cuda:12.8.1-cudnn-runtime-ubuntu24.04

ARG TORCH_VERSION=2.13.0
ARG TORCH_INDEX=https://download.pytorch.org/whl/cu128

RUN apt-get update \
    && apt-get install -y --no-install-recommends python3 python3-venv python3-pip ffmpeg \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/prismatic_cab
RUN python3 -m venv /opt/venv && /opt/venv/bin/pip install --no-cache-dir "torch==${TORCH_VERSION}" --index-url "${TORCH_INDEX}"
COPY pyproject.toml README.md ./
COPY prismatic_cab ./prismatic_cab
RUN /opt/venv/bin/pip install --no-cache-dir ".[wandb]"
COPY vla_scripts ./vla_scripts
COPY configs ./configs

ENV PATH=/opt/venv/bin:$PATH \
    WANDB_MODE=offline \
    PYTHONUNBUFFERED=1
CMD ["python", "vla_scripts/inspect_model.py", "--config_path", "configs/cab_paligemma_3b.yaml"]
