# CPU image of codesign: the package, Prefect and Ray. Build from the repository root:
#   docker build -f docker/Dockerfile -t codesign:cpu .
FROM python:3.11-slim

ENV PIP_NO_CACHE_DIR=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    OMP_NUM_THREADS=1 \
    PREFECT_SERVER_ANALYTICS_ENABLED=false

WORKDIR /opt/codesign
# CPU build of PyTorch first: the PyPI wheel of torch would pull several GB of CUDA libraries.
RUN pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
COPY pyproject.toml README.md ./
COPY codesign_core ./codesign_core
COPY orchestration ./orchestration
COPY tasks ./tasks
COPY flows ./flows
COPY codesign_cli ./codesign_cli
COPY deployments ./deployments
RUN pip install .

# Deployments run from /opt/codesign (their entrypoint is flows/reproduce.py) and write to
# /opt/codesign/runs, a volume owned by the unprivileged user.
RUN useradd --create-home codesign && mkdir -p /opt/codesign/runs && chown codesign /opt/codesign/runs
USER codesign
ENTRYPOINT ["codesign"]
CMD ["--help"]
